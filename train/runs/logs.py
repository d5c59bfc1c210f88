"""The CSV logs of a run directory and SB3's ``evaluations.npz``.

``eval_log.csv`` (SB3 runs): one row per periodic evaluation on the validation episodes
(``env_steps``, ``sb3_timesteps``, ``wall_clock_s``, ``train_wall_s`` and the metrics of
:mod:`train.evaluation.protocol`); ``progress.csv`` (RLlib runs): one row per iteration;
``evaluations.npz``: the periodic evaluations in the layout of SB3's ``EvalCallback``
(``timesteps``, ``results``, ``ep_lengths``). A BenchMARL experiment's evaluations are read in the
form of ``eval_log.csv`` (:mod:`train.runs.benchmarl`).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from train.runs.benchmarl import CONFIG_PKL, read_benchmarl_eval_log

__all__ = ["EVAL_LOG", "PROGRESS", "EVALUATIONS", "append_csv_row", "read_eval_log", "append_evaluations"]

EVAL_LOG = "eval_log.csv"
PROGRESS = "progress.csv"
EVALUATIONS = "evaluations.npz"


def append_csv_row(path: str | Path, row: dict[str, Any]) -> None:
    """Append ``row`` to the CSV log ``path`` of a run (the header first when the file is new)."""
    path = Path(path)
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)


def read_eval_log(run_dir: str | Path) -> list[dict[str, float]]:
    """The rows of a run's ``eval_log.csv`` as numbers, by environment step (a resumed run may
    repeat a step: its last row is kept); ``[]`` without a log. For a BenchMARL experiment folder:
    its periodic evaluations in the same form (:func:`train.runs.benchmarl.read_benchmarl_eval_log`:
    ``env_steps``, ``wall_clock_s`` and the metrics)."""
    p = Path(run_dir) / EVAL_LOG
    if not p.is_file():
        return read_benchmarl_eval_log(Path(run_dir)) if (Path(run_dir) / CONFIG_PKL).is_file() else []
    with open(p, newline="") as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    by_step = {int(r["env_steps"]): r for r in rows}
    return [by_step[s] for s in sorted(by_step)]


def append_evaluations(path: str | Path, timestep: int, returns: list[float], lengths: list[int]) -> None:
    """One evaluation appended to ``evaluations.npz`` (SB3 ``EvalCallback``'s layout)."""
    path = Path(path)
    ts, res, lens = [], [], []
    if path.exists():
        with np.load(path, allow_pickle=False) as z:
            ts, res, lens = list(z["timesteps"]), list(z["results"]), list(z["ep_lengths"])
    ts.append(timestep)
    res.append(np.asarray(returns, float))
    lens.append(np.asarray(lengths, int))
    np.savez(path, timesteps=np.asarray(ts), results=np.asarray(res), ep_lengths=np.asarray(lens))
