"""How much of each policy's force its own wrench needs (train.evaluation.force_need): per policy,
the IQM over the evaluation episodes of the mean max normal force it used, of the least max normal
force that applies the same wrench (the minimax distribution, eq. 36-37), and of the share of its
force that cancels among the fingers instead of moving the object, of the least max normal force
of its wrench averaged over ``--window`` control steps (5: 50 ms; what the wrench needs without its
step-to-step variation) and of the mean change of a finger's normal force per step; with several
runs of a method, also per method over the episodes of its runs pooled.

    python docs/force_need.py --policy baseline oracle RUN_DIR... [--task T --preset P] [--episodes 32]
        [--split id|ood] [--window 5]

Policies and the configuration as for ``coop-push evaluate`` (a run's own config, each run with its
own memory channels, on the same episodes); runs trained with other reward weights are taken as they
are (no reward enters these figures)."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from train.commands.common import add_study_arguments
from train.commands.evaluate import study_policies
from train.config.seeds import evaluation_seeds
from train.evaluation.force_need import force_need
from train.evaluation.splits import split_options
from train.evaluation.statistics import bootstrap_ci, iqm

#: the figures of each episode (train.evaluation.force_need), their column headers and formats
COLUMNS = ("mean_max_normal", "mean_needed_normal", "excess", "mean_needed_smooth", "normal_rate")
HEADERS = ("mean max F_n used (N)", "needed for its wrench (N)", "share that cancels",
           "needed for its WINDOW wrench (N)", "mean abs F_n change per step (N)")
FORMATS = (".2f", ".2f", ".3f", ".2f", ".3f")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(ap)
    ap.add_argument("--window", type=int, default=5,
                    help="control steps the wrench is averaged over for its smoothed need (default 5)")
    args = ap.parse_args(argv)
    if args.window < 1:
        ap.error(f"--window must be a positive int, got {args.window}")
    try:
        cfg, jobs = study_policies(args.policy, args)
        seeds = evaluation_seeds(args.seed, args.episodes)
        opts = split_options(args.split, cfg, seeds)
        rows, methods = [], []
        for name, method, src, own in jobs:
            print(f"evaluating {name} ...", file=sys.stderr, flush=True)
            eps = force_need(src, own, seeds, options=opts, window=args.window)
            rows.append((name, *(np.array([e[k] for e in eps]) for k in COLUMNS)))
            methods.append(method)
    except ValueError as e:
        print(f"force_need.py: error: {e}", file=sys.stderr)
        return 2

    def cell(x: np.ndarray, fmt: str) -> str:
        lo, hi = bootstrap_ci(x)
        return f"{iqm(x):{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"

    def cells(cols: tuple[np.ndarray, ...]) -> str:
        return " | ".join(cell(x, f) for x, f in zip(cols, FORMATS, strict=True))

    head = " | ".join(HEADERS).replace("WINDOW", f"{args.window}-step mean")
    print(f"task={cfg.task} preset={cfg.preset} split={args.split} episodes={len(seeds)} (IQM [95% bootstrap CI])")
    print(f"| policy | {head} |")
    print("| --- " * (len(HEADERS) + 1) + "|")
    for name, *cols in rows:
        print(f"| {name} | {cells(cols)} |")
    if len(set(methods)) < len(methods):
        print("\nper method (the episodes of its runs pooled):")
        print(f"| method | runs | {head} |")
        print("| --- " * (len(HEADERS) + 2) + "|")
        for m in dict.fromkeys(methods):
            mine = [r for r, k in zip(rows, methods, strict=True) if k == m]
            pooled = tuple(np.concatenate([r[i] for r in mine]) for i in range(1, len(COLUMNS) + 1))
            print(f"| {m} | {len(mine)} | {cells(pooled)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
