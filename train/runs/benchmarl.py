"""BenchMARL experiment folders read as runs, beside the run directories of ``coop-push train`` and
``coop-push rllib`` (:func:`train.runs.run_dir.read_run`; ``coop-push compare`` and ``evaluate``).

An experiment folder is what BenchMARL's ``Experiment`` writes (from its command line or
``coop_env.benchmarl_task.make_experiment``): ``config.pkl`` (the task and its config, the algorithm,
model and experiment configs and the seed: BenchMARL's own record, which its
``Experiment.reload_from_file`` reads), ``checkpoints/checkpoint_<frames>.pt`` and, with its csv
logger, ``<name>/scalars/<key>.csv`` (rows ``iteration,value``; ``eval_info_<metric>.csv`` are
logged by ``coop_env.benchmarl_task.CoopPushMetrics``). A save folder holding exactly one experiment
folder is read as that experiment.

:func:`experiment_meta` gives such a folder the metadata of a run directory: ``env_config`` (the
task's :class:`coop_env.EnvConfig`, the same as ``coop-push train --task T`` with the task config's
keywords as flags), ``training`` (:class:`train.config.settings.BenchMARLSettings`: the algorithm,
its name in BenchMARL's registry, the seed, the frame budget, the configs), ``timesteps_done`` (the
frames of the last checkpoint; a BenchMARL frame is one step of one environment) and
``wall_clock_s`` (BenchMARL's ``timers/total_time`` at that checkpoint's iteration: the sum of its
iterations' times, evaluations included, the set-up before the first one not; ``None`` without the
csv log). :func:`read_benchmarl_eval_log` reads the periodic evaluations as the rows of
:func:`train.runs.logs.read_eval_log`.

``config.pkl`` is a pickle, and reading it runs code it names: read only trusted folders (as
BenchMARL's own reload does). Reading needs ``benchmarl`` (``ValueError`` saying so otherwise).
"""

from __future__ import annotations

import csv
import pickle
import re
from pathlib import Path
from typing import Any

from coop_env.metrics import METRICS
from train.config.settings import BenchMARLSettings

__all__ = ["CONFIG_PKL", "CHECKPOINTS", "experiment_folder", "experiment_meta", "read_benchmarl_eval_log"]

#: BenchMARL's record of an experiment, in the experiment folder
CONFIG_PKL = "config.pkl"
#: the folder of BenchMARL's checkpoints, ``checkpoint_<frames>.pt``
CHECKPOINTS = "checkpoints"
_CHECKPOINT = re.compile(r"checkpoint_(\d+)\.pt")
#: the objects pickled one after the other in ``config.pkl`` (BenchMARL's ``Experiment._setup_name``)
_PICKLED = ("task", "task_config", "algorithm_config", "model_config", "seed", "experiment_config",
            "critic_model_config", "callbacks")


def _is_experiment(p: Path) -> bool:
    return (p / CONFIG_PKL).is_file()


def experiment_folder(path: str | Path) -> Path | None:
    """The BenchMARL experiment folder ``path`` is, or the one it holds; ``None`` if neither;
    ``ValueError`` for a folder holding several."""
    p = Path(path)
    if _is_experiment(p):
        return p
    if not p.is_dir():
        return None
    inner = sorted(d for d in p.iterdir() if d.is_dir() and _is_experiment(d))
    if len(inner) > 1:
        raise ValueError(f"{path} holds {len(inner)} BenchMARL experiment folders "
                         f"({', '.join(d.name for d in inner)}); name one of them")
    return inner[0] if inner else None


def _checkpoints(folder: Path) -> dict[int, Path]:
    """frames -> checkpoint file."""
    d = folder / CHECKPOINTS
    found = ((_CHECKPOINT.fullmatch(f.name), f) for f in d.iterdir()) if d.is_dir() else ()
    return {int(m.group(1)): f for m, f in found if m}


def _scalars(folder: Path, key: str) -> dict[int, float]:
    """iteration -> value of the csv log ``scalars/<key>.csv`` (a restored experiment may repeat an
    iteration: its last row is kept); ``{}`` without it."""
    p = folder / folder.name / "scalars" / f"{key}.csv"
    if not p.is_file():
        return {}
    with open(p, newline="") as f:
        return {int(float(r[0])): float(r[1]) for r in csv.reader(f) if len(r) >= 2}


def _jsonable(x: Any) -> Any:
    """A config value as JSON (classes by their import path, other objects by their ``repr``)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    if isinstance(x, type):
        return f"{x.__module__}.{x.__qualname__}"
    return repr(x)


def _read_config(folder: Path) -> dict[str, Any]:
    try:
        from benchmarl.algorithms import algorithm_config_registry  # benchmarl: optional (.[marl])
    except ImportError as e:
        raise ValueError(f"{folder} is a BenchMARL experiment folder; reading it needs benchmarl "
                         "(pip install coop-push[marl] and benchmarl --no-deps, see docs/ecosystem.md)") from e
    with open(folder / CONFIG_PKL, "rb") as f:
        cfg = {k: pickle.load(f) for k in _PICKLED}
    task = cfg["task"]
    if task.env_name() != "coop_push":
        raise ValueError(f"{folder}: a BenchMARL experiment on {task.env_name()}/{task.name.lower()}, "
                         "expected one on a coop_push task")
    algo = cfg["algorithm_config"]
    cfg["algorithm"] = next((n for n, c in algorithm_config_registry.items() if type(algo) is c),
                            algo.associated_class().__name__.lower())
    return cfg


def experiment_meta(folder: Path) -> tuple[dict[str, Any], Path]:
    """``(run metadata, last checkpoint file)`` of the BenchMARL experiment ``folder`` (module
    docstring); ``ValueError`` without a checkpoint or for another environment than coop-push."""
    ckpts = _checkpoints(folder)
    if not ckpts:
        raise ValueError(f"{folder}: a BenchMARL experiment folder without checkpoints (expected "
                         f"{CHECKPOINTS}/checkpoint_<frames>.pt; set experiment.checkpoint_at_end=true)")
    cfg = _read_config(folder)
    task, exp = cfg["task"], cfg["experiment_config"]
    task.config = cfg["task_config"]
    frames = max(ckpts)
    algo = cfg["algorithm_config"]
    settings = BenchMARLSettings(
        mode=cfg["algorithm"], seed=int(cfg["seed"]),
        timesteps=int(exp.get_max_n_frames(algo.on_policy()) or 0), eval_episodes=int(exp.evaluation_episodes),
        **{k: _jsonable(vars(cfg[k])) for k in ("algorithm_config", "experiment_config", "model_config",
                                                 "critic_model_config")})
    at = {f: i for i, f in _scalars(folder, "counters_total_frames").items()}
    wall = _scalars(folder, "timers_total_time").get(at.get(float(frames), -1))
    meta = {"name": folder.name, "env_config": task.env_config().to_dict(), "training": settings.to_dict(),
            "timesteps_done": frames, "wall_clock_s": wall, "interrupted": frames < settings.timesteps,
            "checkpoint": str(ckpts[frames].relative_to(folder)), "checkpoint_step": frames}
    return meta, ckpts[frames]


def read_benchmarl_eval_log(folder: Path) -> list[dict[str, float]]:
    """BenchMARL's periodic evaluations (``eval_info_<metric>``, :class:`coop_env.benchmarl_task.CoopPushMetrics`)
    as rows of :func:`train.runs.logs.read_eval_log`, by environment step: ``env_steps`` (BenchMARL's
    total frames after that iteration), ``iteration``, ``wall_clock_s`` (its total time) and the
    metrics; ``[]`` without the csv logs of every metric. BenchMARL's own evaluation episodes (its
    ``evaluation_episodes``, seeded by the experiment), not coop-push's validation seeds."""
    frames = _scalars(folder, "counters_total_frames")
    total = _scalars(folder, "timers_total_time")
    logged = {m: _scalars(folder, f"eval_info_{m}") for m in METRICS}
    if not all(logged.values()):
        return []
    rows = [{"env_steps": frames[i], "iteration": float(i), "wall_clock_s": total.get(i, float("nan")),
             **{m: logged[m][i] for m in METRICS}}
            for i in sorted(logged[METRICS[0]]) if i in frames and all(i in v for v in logged.values())]
    return rows
