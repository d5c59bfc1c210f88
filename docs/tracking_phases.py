"""Where each policy's error and force fall in time, and what the analytic planners reach with fast
gains: per policy, the IQM over the evaluation episodes of the rms position error and the mean max
normal force over the whole episode, over its first ``--transient`` seconds and over the rest; with
``--bandwidth W...``, also the analytic policies given with their gains replaced by critically damped
ones (``K1 = W^2 I``, ``K2 = 2 W I``, eq. 21; :func:`baselines.hinf.critically_damped_gains`) and
``R = rho^2 I`` with ``--rho`` (default 5: the H-infinity term ``R^-1 B^T P`` then adds under 1 % to
the gains). Ratios are to the planner's (``baseline``, the paper's gains) error and to the oracle's
force on the same episodes; several runs of one method are also pooled per method.

    python docs/tracking_phases.py --policy baseline oracle RUN_DIR... [--bandwidth 10 20 30 40]
        [--rho 5] [--transient 1.0] [--task T --preset P] [--episodes 32] [--split id|ood]

Policies and the configuration as for ``coop-push evaluate`` (each run with its own config and
memory channels, on the same episodes; reward weights are ignored, no reward enters these figures)."""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from typing import Any

import numpy as np

from baselines.hinf import critically_damped_gains
from baselines.policy import POLICY_NAMES, make_policy
from coop_env.config import EnvConfig
from train.commands.common import add_study_arguments
from train.commands.evaluate import study_policies
from train.config.seeds import evaluation_seeds
from train.evaluation.protocol import evaluate_policy_on_seeds
from train.evaluation.splits import split_options
from train.evaluation.statistics import bootstrap_ci, iqm

#: the per-episode columns, in table order: (key, header, format)
COLUMNS = (("rms_pos_err", "rms pos err (cm)", ".3f"), ("mean_max_normal", "mean max F_n (N)", ".2f"),
           ("err_transient", "err, t < T (cm)", ".3f"), ("err_after", "err, t >= T (cm)", ".3f"),
           ("force_transient", "F_n, t < T (N)", ".2f"), ("force_after", "F_n, t >= T (N)", ".2f"))


def phase_metrics(result: dict[str, Any], steps: int) -> dict[str, np.ndarray]:
    """Per episode of :func:`evaluate_policy_on_seeds`'s ``result``: the whole-episode rms position
    error (cm) and mean max normal force (N), and both over the first ``steps`` control steps and
    over the rest (NaN where an episode ended before ``steps``)."""
    pos, fmax = result["traces"]["pos_err"], result["traces"]["max_normal"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices: episodes that ended early
        return {"rms_pos_err": 100 * np.array([e["rms_pos_err"] for e in result["episodes"]]),
                "mean_max_normal": np.array([e["mean_max_normal"] for e in result["episodes"]]),
                "err_transient": 100 * np.sqrt(np.nanmean(pos[:steps] ** 2, axis=0)),
                "err_after": 100 * np.sqrt(np.nanmean(pos[steps:] ** 2, axis=0)),
                "force_transient": np.nanmean(fmax[:steps], axis=0),
                "force_after": np.nanmean(fmax[steps:], axis=0)}


def fast_gains_policy(name: str, bandwidth: float, rho: float) -> Any:
    """A factory for :func:`evaluate_policy_on_seeds`: analytic policy ``name`` with critically
    damped gains of ``bandwidth`` rad/s and ``R = rho^2 I``."""
    K1, K2 = critically_damped_gains(bandwidth)

    def factory(cfg: EnvConfig, n: int, core: Any) -> Any:
        return make_policy(name, cfg, n, core=core, K1=K1, K2=K2, rho=rho)

    return factory


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bandwidth", nargs="*", type=float, default=[],
                    help="rad/s: also the analytic policies given with critically damped gains")
    ap.add_argument("--rho", type=float, default=5.0, help="rho of the fast-gain rows (R = rho^2 I)")
    ap.add_argument("--transient", type=float, default=1.0, help="seconds counted as the transient")
    add_study_arguments(ap)
    args = ap.parse_args(argv)
    try:
        if not math.isfinite(args.transient) or args.transient <= 0:
            raise ValueError(f"transient must be a finite number of seconds > 0, got {args.transient}")
        if not math.isfinite(args.rho) or args.rho <= 0:
            raise ValueError(f"rho must be a finite number > 0, got {args.rho}")
        cfg, given = study_policies(args.policy, args)
        seeds = evaluation_seeds(args.seed, args.episodes)
        opts = split_options(args.split, cfg, seeds)
        steps = max(1, round(args.transient / cfg.control_dt))
        jobs: list[tuple[str, str, Any, EnvConfig]] = [("baseline", "baseline", "baseline", cfg),
                                                       ("oracle", "oracle", "oracle", cfg)]
        jobs += [j for j in given if j[2] not in ("baseline", "oracle")]
        for w in args.bandwidth:
            critically_damped_gains(w)  # refuse a bad bandwidth before any evaluation
            for p in args.policy:
                if p in POLICY_NAMES:
                    tag = f"{p}, {w:g} rad/s"
                    jobs.append((tag, tag, fast_gains_policy(p, w, args.rho), cfg))
        rows = []
        for name, method, src, own in jobs:
            print(f"evaluating {name} ...", file=sys.stderr, flush=True)
            rows.append((name, method, phase_metrics(evaluate_policy_on_seeds(src, own, seeds, options=opts),
                                                     steps)))
    except ValueError as e:
        print(f"tracking_phases.py: error: {e}", file=sys.stderr)
        return 2

    err0 = iqm(rows[0][2]["rms_pos_err"])
    force0 = iqm(rows[1][2]["mean_max_normal"])

    def cell(x: np.ndarray, fmt: str) -> str:
        x = x[np.isfinite(x)]  # episodes that ended within the transient have no "after"
        if not x.size:
            return "-"
        lo, hi = bootstrap_ci(x)
        return f"{iqm(x):{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"

    def line(label: str, m: dict[str, np.ndarray], extra: str = "") -> str:
        ratios = f"{iqm(m['rms_pos_err']) / err0:.2f} | {iqm(m['mean_max_normal']) / force0:.2f}"
        return f"| {label} |{extra} {ratios} | " + " | ".join(cell(m[k], f) for k, _, f in COLUMNS) + " |"

    heads = " | ".join(h.replace("T", f"{args.transient:g} s") for _, h, _ in COLUMNS)
    print(f"task={cfg.task} preset={cfg.preset} split={args.split} episodes={len(seeds)} "
          f"(IQM [95% bootstrap CI]; ratios to the planner's error and the oracle's force)")
    print(f"| policy | err / planner's | force / oracle's | {heads} |")
    print("| --- |" + " --- |" * (2 + len(COLUMNS)))
    for name, _, m in rows:
        print(line(name, m))
    methods = [r[1] for r in rows]
    if len(set(methods)) < len(methods):
        print("\nper method (the episodes of its runs pooled):")
        print(f"| method | runs | err / planner's | force / oracle's | {heads} |")
        print("| --- |" + " --- |" * (3 + len(COLUMNS)))
        for meth in dict.fromkeys(methods):
            mine = [r[2] for r in rows if r[1] == meth]
            pooled = {k: np.concatenate([m[k] for m in mine]) for k, _, _ in COLUMNS}
            print(line(meth, pooled, f" {len(mine)} |"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
