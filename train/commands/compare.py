"""``coop-push compare``: learned runs against the planner on the same evaluation seeds
(:mod:`train.reports.compare`: table, plots, marl-eval JSON)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from baselines.policy import POLICY_NAMES
from train.evaluation.splits import SPLITS
from train.reports.compare import compare
from train.reports.tables import results_table

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="*", help="training run directories")
    parser.add_argument("--baseline", default="baseline", choices=POLICY_NAMES)
    parser.add_argument("--analytic", nargs="*", default=[], choices=POLICY_NAMES,
                        help="further analytic policies to include (e.g. pd-lp oracle qp)")
    parser.add_argument("--episodes", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed list index")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--bootstrap", type=int, default=2000, help="bootstrap replicates")
    parser.add_argument("--split", choices=SPLITS, default="id",
                        help="id: the preset's friction; ood: held-out friction; both: id plus an "
                             "ood section with the generalisation gap")
    parser.add_argument("--allow-reward-difference", action="store_true",
                        help="accept runs trained with other reward weights (same dynamics); "
                             "the first run's config defines the evaluation")


def run(args: argparse.Namespace) -> int:
    try:
        res = compare(args.runs, args.out, baseline=args.baseline, analytic=tuple(args.analytic),
                      episodes=args.episodes, seed=args.seed, n_boot=args.bootstrap,
                      allow_reward_difference=args.allow_reward_difference, split=args.split)
    except ValueError as e:
        print(f"coop-push compare: error: {e}", file=sys.stderr)
        return 2
    print(results_table(res))
    print(f"\nreport: {Path(args.out) / 'report.md'}")
    return 0
