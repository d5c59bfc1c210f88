"""``coop-push compare``: learned runs against the planner on the same evaluation seeds
(:mod:`train.reports.compare`: table, plots, marl-eval JSON)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from baselines.policy import POLICY_NAMES
from train.commands.common import add_evaluation_arguments
from train.reports.compare import compare
from train.reports.tables import results_table

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="*", help="training run directories")
    parser.add_argument("--baseline", default="baseline", choices=POLICY_NAMES)
    parser.add_argument("--analytic", nargs="*", default=[], choices=POLICY_NAMES,
                        help="further analytic policies to include (e.g. pd-lp oracle qp)")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--bootstrap", type=int, default=2000, help="bootstrap replicates")
    add_evaluation_arguments(parser)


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
