"""The run directory: what a training run writes, and any run read back.

Both learners write the same layout (``coop-push train``, ``coop-push rllib``):

- ``config.json``: the run's metadata (:func:`new_meta`): ``name``, ``env_config``
  (``EnvConfig.to_dict()``), ``training`` (the settings' ``to_dict()``, whose ``framework`` tells
  the learners apart), ``versions``, ``timesteps_done``, clocks, ``interrupted``; and the pointer to
  the last whole checkpoint (:mod:`train.runs.checkpoint`);
- ``checkpoints/STEP-ID/``: that checkpoint's files (SB3: ``model.zip``, ``normalization.npz``,
  ``vecnormalize.pkl``; RLlib: ``rllib/``) with a copy of ``config.json``;
- the logs (:mod:`train.runs.logs`): ``eval_log.csv`` and ``evaluations.npz`` (SB3),
  ``progress.csv`` (RLlib); SB3 also writes TensorBoard files under ``tb/``.

A BenchMARL experiment folder is read as a run too (:mod:`train.runs.benchmarl`), with the same
metadata (``framework`` ``benchmarl``).

:func:`read_run` reads any run, also one written by an earlier version (no ``framework``: an SB3
run; no checkpoint pointer: the files at the top level), into a :class:`Run` that knows its
framework, method, settings and last whole checkpoint.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import coop_env
from coop_env import EnvConfig, make_config
from train.config.methods import FRAMEWORKS, Method, framework_of, method_of, run_name
from train.config.settings import PPOSettings
from train.runs.benchmarl import CHECKPOINTS, CONFIG_PKL, experiment_folder, experiment_meta
from train.runs.checkpoint import is_run_dir, latest

__all__ = ["Run", "read_run", "resume_run", "new_meta", "versions", "config_diff", "check_env_config",
           "OBSERVATION_OPTIONS", "evaluation_config",
           "default_run_dir", "IGNORED_CONFIG_KEYS"]

#: configuration keys that do not change the task (ignored when comparing configurations)
IGNORED_CONFIG_KEYS = ("render_mode", "render_pressure")


@dataclass(frozen=True)
class Run:
    """A run directory read back: its ``config.json`` and its last whole checkpoint."""

    path: Path
    meta: dict[str, Any]
    checkpoint: Path  # the directory holding the checkpoint's files (BenchMARL: the checkpoint file)

    @property
    def framework(self) -> str:
        return framework_of(self.meta["training"])

    @property
    def method(self) -> Method:
        return method_of(self.meta["training"])

    @property
    def label(self) -> str:
        """The run's name in reports (:meth:`train.config.methods.Method.label`)."""
        return self.method.label(self.meta["env_config"], self.meta.get("training"))

    @property
    def name(self) -> str:
        return self.meta.get("name", self.path.name)

    @property
    def settings(self) -> PPOSettings:
        """The training settings (of the run's framework)."""
        return FRAMEWORKS[self.framework].settings.from_dict(self.meta["training"])

    @property
    def env_config(self) -> EnvConfig:
        return make_config(**self.meta["env_config"])


def read_run(path: str | Path) -> Run:
    """The run in ``path`` at its last whole checkpoint: a run directory of ``coop-push train`` or
    ``coop-push rllib`` (its ``config.json``), or a BenchMARL experiment folder, or a folder holding
    exactly one (:mod:`train.runs.benchmarl`; ``path`` is then the experiment folder and
    ``checkpoint`` its last checkpoint file); ``ValueError`` naming ``path`` and what was expected
    if it is none."""
    if not (Path(path) / "config.json").is_file():
        folder = experiment_folder(path)
        if folder is None:
            raise ValueError(f"{path} is not a run: expected a run directory of coop-push train or coop-push "
                             f"rllib (a config.json) or a BenchMARL experiment folder ({CONFIG_PKL} and "
                             f"{CHECKPOINTS}/checkpoint_<frames>.pt), or a folder holding exactly one")
        meta, ckpt = experiment_meta(folder)
        return Run(folder, meta, ckpt)
    meta, ckpt = latest(path)
    if not isinstance(meta, dict) or "env_config" not in meta or "training" not in meta:
        raise ValueError(f"{path}: its config.json is not that of a coop-push train or coop-push rllib run")
    return Run(Path(path), meta, ckpt)


def resume_run(path: str | Path, framework: str | None = None) -> Run:
    """The run in ``path`` to resume; ``ValueError`` saying what was expected otherwise
    (``framework``: runs of that framework only)."""
    if not Path(path).is_dir() or not is_run_dir(path):
        raise ValueError(f"--resume {path}: not a run directory (expected a directory with the "
                         "config.json of a coop-push train or coop-push rllib run)")
    run = read_run(path)
    if framework is not None and run.framework != framework:
        raise ValueError(f"--resume {path}: a {run.framework} run, expected a {framework} run "
                         f"(resume it with coop-push {FRAMEWORKS[run.framework].command})")
    return run


def versions(**packages: str) -> dict[str, str]:
    """The ``versions`` entry of ``config.json``: coop-push, ``packages`` (name -> version), numpy
    and Python."""
    return {"coop_push": coop_env.__version__, **packages, "numpy": np.__version__,
            "python": sys.version.split()[0]}


def new_meta(name: str, env_cfg: EnvConfig, settings: PPOSettings, versions: dict[str, str],
             **extra: Any) -> dict[str, Any]:
    """The ``config.json`` of a run that starts (``extra``: the learner's own counters)."""
    return {"name": name, "env_config": env_cfg.to_dict(), "training": settings.to_dict(),
            "versions": versions, "timesteps_done": 0, **extra, "wall_clock_s": 0.0,
            "interrupted": False, "started_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def default_run_dir(m: Method, cfg: EnvConfig, seed: int) -> Path:
    """``runs/METHOD-TASK-PRESET-sSEED``."""
    return Path("runs") / run_name(m, seed, cfg.task, cfg.preset)


def _normalise_config(d: dict[str, Any]) -> dict[str, Any]:
    d = json.loads(json.dumps(d))
    for k in IGNORED_CONFIG_KEYS:
        d.pop(k, None)
    return d


def _same(x: Any, y: Any) -> bool:
    """Equal, with numbers compared to 1e-9 relative (geometry is recomputed on loading)."""
    if isinstance(x, dict) and isinstance(y, dict):
        return set(x) == set(y) and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_same(u, v) for u, v in zip(x, y, strict=True))
    num = (int, float)
    if isinstance(x, num) and isinstance(y, num) and not isinstance(x, bool) \
            and not isinstance(y, bool):
        return bool(np.isclose(x, y, rtol=1e-9, atol=1e-12))
    return x == y


def config_diff(a: dict[str, Any], b: dict[str, Any], ignore: tuple[str, ...] = ()) -> list[str]:
    """Sorted keys whose values differ between two ``cfg.to_dict()`` dictionaries (ignoring
    rendering options and the keys in ``ignore``)."""
    a, b = _normalise_config(a), _normalise_config(b)
    return sorted(k for k in set(a) | set(b)
                  if k not in ignore and not _same(a.get(k), b.get(k)))


#: env options that only add to what a policy observes (the task, physics, reward and episodes do
#: not depend on them): a run is evaluated with its own (:func:`evaluation_config`)
OBSERVATION_OPTIONS: tuple[str, ...] = ("memory",)


def evaluation_config(run: Run, config: EnvConfig) -> EnvConfig:
    """The configuration ``run`` is evaluated in beside other policies: ``config``, with the run's
    own :data:`OBSERVATION_OPTIONS` (memory channels), so that runs with and without them are
    evaluated on the same episodes; any other difference is left to :func:`check_env_config`."""
    saved, asked = run.meta["env_config"], config.to_dict()
    own = {k: saved.get(k) for k in config_diff(saved, asked) if k in OBSERVATION_OPTIONS}
    return make_config(**{**asked, **own}) if own else config


def check_env_config(run: Run, config: EnvConfig | None, ignore_reward: bool = False) -> EnvConfig:
    """The env configuration a run's policy acts in: ``config``, refused with ``ValueError``
    naming the differing keys when the run was trained on another one (``ignore_reward``: other
    ``reward_weights`` are accepted); ``None``: the run's own."""
    saved = run.meta["env_config"]
    if config is None:
        return make_config(**saved)
    asked = config.to_dict()
    diff = config_diff(saved, asked, ignore=("reward_weights",) if ignore_reward else ())
    if diff:
        detail = ", ".join(f"{k}: trained {saved.get(k)!r} vs asked {asked.get(k)!r}" for k in diff)
        raise ValueError(f"checkpoint {run.path} was trained on a different env config; "
                         f"differing keys {diff} ({detail})")
    return config
