"""The comparison's runs in the layout of marl-eval (Gorsane et al. 2022, the standardised
cooperative-MARL protocol; ``marl_eval.utils.data_processing_utils``): env ``coop-push``, task
``TASK-PRESET`` (``-ood`` for the held-out split), one entry per method (its report name,
:meth:`train.config.methods.Method.label`) and training seed, the learning curve as ``step_k`` entries
and the evaluation episodes as ``absolute_metrics``, every metric higher-is-better (errors and forces
negated, ``neg_*``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coop_env import EnvConfig
from train.evaluation.protocol import METRICS

__all__ = ["MARL_EVAL_METRICS", "MARL_EVAL_ENV", "marl_eval_task", "marl_eval_runs", "marl_eval_layout"]

#: our metric -> (its marl-eval name, sign making it higher-is-better)
MARL_EVAL_METRICS: dict[str, tuple[str, float]] = {
    "return": ("return", 1.0), "success": ("success_rate", 1.0),
    "rms_pos_err": ("neg_rms_pos_err_m", -1.0), "rms_theta_err": ("neg_rms_theta_err_rad", -1.0),
    "mean_max_normal": ("neg_mean_max_normal_n", -1.0), "peak_normal": ("neg_peak_normal_n", -1.0),
    "final_pos_err": ("neg_final_pos_err_m", -1.0), "final_theta_err": ("neg_final_theta_err_rad", -1.0),
}
MARL_EVAL_ENV = "coop-push"


def marl_eval_task(config: EnvConfig, split: str = "id") -> str:
    """The marl-eval task name of a configuration: ``TASK-PRESET`` (e.g. ``circle-pressure``),
    ``TASK-PRESET-ood`` for the held-out friction split."""
    return f"{config.task}-{config.preset}" + ("-ood" if split == "ood" else "")


def _marl_metrics(values: dict[str, Any]) -> dict[str, list[float]]:
    """``{metric: value or list}`` in our names -> marl-eval names, signs applied, as lists."""
    out = {}
    for m, (name, sign) in MARL_EVAL_METRICS.items():
        v = values[m]
        out[name] = [sign * float(x) for x in (v if isinstance(v, (list, tuple, np.ndarray)) else [v])]
    return out


def marl_eval_runs(learned: list[tuple[str, dict, dict | None, list[dict]]],
                   analytic: dict[str, list[dict]], level: Any) -> list[dict[str, Any]]:
    """The runs of the marl-eval file: ``learned`` = ``(method, config.json, eval_log columns or
    None, test episodes)`` per run, ``analytic`` = test episodes per analytic policy, ``level(name,
    (seed, eval_episodes))`` = an analytic policy's mean metrics on a run's validation seeds.

    marl-eval needs the same runs and logging steps for every algorithm of a task: every run keeps
    the first ``K`` evaluations of its ``eval_log.csv`` (``K`` = the fewest of any run; ``step_count``
    = environment steps, metric = the validation mean, ``elapsed_time`` = wall clock); an analytic
    policy (no training) appears once per training seed (``seed_S``) with its level on that seed's
    validation episodes at the same step counts; without any evaluation log a single ``step_0`` holds
    the test episodes. ``absolute_metrics``: the per-episode values on the evaluation seeds."""
    counts = [len(c["env_steps"]) for _, _, c, _ in learned if c is not None]
    K = min(counts) if counts and len(counts) == len(learned) else 0
    out, grid = [], {}
    for name, meta, c, eps in learned:
        tc = meta["training"]
        run = f"seed_{tc['seed']}"
        per_ep = {m: [e[m] for e in eps] for m in METRICS}
        if K:
            steps = [(int(c["env_steps"][k]), float(c["wall_clock_s"][k]),
                      {m: float(c[m][k]) for m in METRICS}) for k in range(K)]
        else:
            steps = [(int(meta.get("timesteps_done", 0)), float(meta.get("wall_clock_s") or 0.0), per_ep)]
        grid.setdefault(run, ((int(tc["seed"]), int(tc.get("eval_episodes", 16))), steps))
        out.append({"algorithm": name, "run": run, "steps": steps, "absolute": per_ep})
    for name, eps in analytic.items():
        per_ep = {m: [e[m] for e in eps] for m in METRICS}
        if not grid:
            out.append({"algorithm": name, "run": "seed_0", "steps": [(0, 0.0, per_ep)],
                        "absolute": per_ep})
        for run, (key, steps) in grid.items():
            lv = level(name, key) if K else per_ep
            out.append({"algorithm": name, "run": run, "absolute": per_ep,
                        "steps": [(n, 0.0, lv) for n, _, _ in steps]})
    return out


def marl_eval_layout(task: str, runs: list[dict[str, Any]], env: str = MARL_EVAL_ENV) -> dict[str, Any]:
    """The marl-eval JSON layout (Gorsane et al. 2022; ``marl_eval.utils.data_processing_utils``):
    ``{env: {task: {algorithm: {run: {"step_k": {"step_count": n, "elapsed_time": s, metric: [..]},
    "absolute_metrics": {metric: [..]}}}}}}``, metrics higher-is-better (:data:`MARL_EVAL_METRICS`:
    errors and forces negated, named ``neg_*`` with their unit). ``runs``: :func:`marl_eval_runs`."""
    algos: dict[str, dict[str, Any]] = {}
    for r in runs:
        entry = {f"step_{k}": {"step_count": n, "elapsed_time": t, **_marl_metrics(vals)}
                 for k, (n, t, vals) in enumerate(r["steps"])}
        entry["absolute_metrics"] = _marl_metrics(r["absolute"])
        algos.setdefault(r["algorithm"], {})[r["run"]] = entry
    return {env: {task: algos}}
