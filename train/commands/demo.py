"""``coop-push demo``: the main job (:mod:`train.experiments.demo`): the planner and its ablations,
brief PPO, everything evaluated on the same seeds, one report."""

from __future__ import annotations

import argparse

from coop_env.config import add_env_arguments, env_config_from_args
from train.experiments.demo import BUDGETS, demo

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--budget", choices=tuple(BUDGETS), default="default",
                        help="tiny (tests, seconds), small (a tenth of the default budget), default")
    parser.add_argument("--timesteps", type=int, default=None,
                        help="environment steps per PPO run (overrides the budget)")
    parser.add_argument("--episodes", type=int, default=None, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="training and evaluation seed")
    parser.add_argument("--out", default="runs/demo", help="output directory (default runs/demo)")
    add_env_arguments(parser, only=("task", "preset", "f_max", "max_cycles", "force_weight"))
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    demo(args.out, env_config_from_args(args), args.budget, args.timesteps, args.episodes, int(args.seed),
         progress_bar=not args.no_progress)
    return 0
