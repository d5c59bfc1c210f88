"""RLlib PPO training (``coop-push rllib``), locally or on a Ray cluster, with whole checkpoints.

Budget: ``timesteps`` counts environment steps (RLlib's ``num_env_steps_sampled_lifetime``), as
``coop-push train`` does. The run directory (:mod:`train.runs.run_dir`): ``config.json`` (the
settings with ``"framework": "rllib"``) and ``checkpoints/<step>-<id>/rllib/`` (the RLlib
checkpoint of ``algo.save_to_path``), committed as a whole by :func:`train.runs.checkpoint.commit`;
``progress.csv`` (one row per iteration). A checkpoint is written every ``checkpoint_freq``
environment steps and also, after an iteration, when ``checkpoint_every_s`` seconds of wall clock
passed since the last one (default 300 s), so that a run that Ray loses (a node's heartbeat missed
under load) keeps its progress. SIGINT/SIGTERM stop after the current iteration and write the
checkpoint; resuming rebuilds the algorithm from ``config.json`` and restores the checkpoint
(``algo.restore_from_path``). RLlib checkpoints are pickles: load only trusted ones.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import torch

from coop_env import EnvConfig
from train.config.settings import RLlibConfig
from train.learners.process import StopOnSignal
from train.learners.rllib.algorithm import ppo_config
from train.learners.rllib.cluster import connect
from train.runs.checkpoint import commit, latest
from train.runs.logs import PROGRESS, append_csv_row
from train.runs.run_dir import new_meta, versions

__all__ = ["RLLIB_DIR", "train", "save"]

#: subdirectory of a checkpoint directory holding RLlib's own checkpoint
RLLIB_DIR = "rllib"
#: iterations in a row that sample nothing before a training gives up (env runners lost)
MAX_IDLE_ITERATIONS = 10


def save(out: Path, algo: Any, meta: dict[str, Any]) -> Path:
    """Commit ``algo``'s checkpoint and ``meta`` as one whole checkpoint of ``out``."""
    return commit(out, lambda d: algo.save_to_path(str((d / RLLIB_DIR).resolve())), meta,
                  int(meta["timesteps_done"]))


def train(env_cfg: EnvConfig, tc: RLlibConfig | dict[str, Any], out: str | Path, resume: bool = False,
          verbose: int = 1, name: str | None = None,
          on_checkpoint: Callable[[Path, dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Train (or resume) an RLlib PPO run in ``out`` on the connected Ray
    (:func:`train.learners.rllib.cluster.connect`; started locally if not); returns the final
    ``config.json`` contents. On resume the run's stored settings are used, with ``tc``'s
    ``timesteps``. ``on_checkpoint(dir, meta)`` is called after every committed checkpoint (Ray
    Tune reporting)."""
    import ray  # ray: optional (.[ray])

    tc = RLlibConfig.from_dict(tc) if isinstance(tc, dict) else tc
    tc.validate()
    out = Path(out).resolve()
    if not ray.is_initialized():
        connect(None)
    if resume:
        meta, ckpt = latest(out)
        tc = dataclasses.replace(RLlibConfig.from_dict(meta["training"]), timesteps=tc.timesteps)
        meta["training"] = tc.to_dict()
    else:
        meta = new_meta(name or out.name, env_cfg, tc, versions(
            ray=ray.__version__, torch=torch.__version__, gymnasium=gymnasium.__version__), iterations=0)
    done0, total = int(meta["timesteps_done"]), tc.timesteps
    out.mkdir(parents=True, exist_ok=True)
    if done0 >= total:
        if verbose:
            print(f"{out}: already at {done0} of {total} steps")
        return meta
    algo = ppo_config(env_cfg, tc).build_algo()
    try:
        if resume:
            algo.restore_from_path(str((ckpt / RLLIB_DIR).resolve()))
        t0, wall0 = time.time(), float(meta.get("wall_clock_s", 0.0))
        next_ckpt, last_ckpt = done0 + tc.checkpoint_freq, time.monotonic()
        if verbose:
            print(f"training {meta['name']}: rllib mode={tc.mode} task={env_cfg.task} "
                  f"preset={env_cfg.preset} seed={tc.seed} runners={tc.num_env_runners} "
                  f"steps {done0}->{total} -> {out}", flush=True)
        with StopOnSignal() as stop:
            done, idle = done0, 0
            while done < total and not stop.requested:
                it0 = time.time()
                res = algo.train()
                n = _iter_steps(res)  # this iteration's env steps (all runners)
                done += n
                idle = 0 if n else idle + 1
                if idle >= MAX_IDLE_ITERATIONS:
                    raise RuntimeError(f"{out}: {MAX_IDLE_ITERATIONS} iterations in a row sampled nothing "
                                       "(env runners lost and not restarted?)")
                meta["iterations"] = int(meta.get("iterations", 0)) + 1
                meta["timesteps_done"] = done
                meta["wall_clock_s"] = wall0 + time.time() - t0
                _progress_row(out / PROGRESS, res, done, meta, time.time() - it0)
                by_time = 0 < tc.checkpoint_every_s <= time.monotonic() - last_ckpt
                if (done >= next_ckpt or by_time) and done < total and not stop.requested:
                    while next_ckpt <= done:
                        next_ckpt += tc.checkpoint_freq
                    d = save(out, algo, meta)
                    last_ckpt = time.monotonic()
                    if on_checkpoint is not None:
                        on_checkpoint(d, meta)
            meta["interrupted"] = bool(stop.requested)
            meta["signal"] = stop.signal
            meta["wall_clock_s"] = wall0 + time.time() - t0
            d = save(out, algo, meta)
            if on_checkpoint is not None:
                on_checkpoint(d, meta)
    finally:
        algo.stop()
    if verbose:
        state = "interrupted" if meta["interrupted"] else "done"
        print(f"{state}: {meta['timesteps_done']} environment steps ({meta['wall_clock_s']:.0f} s); "
              f"checkpoint in {out}", flush=True)
    return latest(out)[0]


def _iter_steps(res: dict[str, Any]) -> int:
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED  # ray: optional

    return int(res.get(ENV_RUNNER_RESULTS, {}).get(NUM_ENV_STEPS_SAMPLED, 0) or 0)


def _progress_row(path: Path, res: dict[str, Any], done: int, meta: dict[str, Any], dt: float) -> None:
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, EPISODE_RETURN_MEAN  # ray: optional

    er = res.get(ENV_RUNNER_RESULTS, {})
    steps = _iter_steps(res)
    row = {"iteration": meta["iterations"], "env_steps": done, "iteration_env_steps": steps,
           "env_steps_per_s": round(steps / dt, 1) if dt > 0 else float("nan"),
           "wall_clock_s": round(meta["wall_clock_s"], 2),
           "episode_return_mean": er.get(EPISODE_RETURN_MEAN, float("nan")),
           "num_healthy_env_runners": res.get("num_healthy_workers",
                                              res.get("num_healthy_env_runners", ""))}
    append_csv_row(path, row)
