"""``coop-push pareto``: tracking against force, the Pareto front of the learned methods over the
reward's force weight (:mod:`train.experiments.pareto`)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from coop_env.config import add_env_arguments, env_kwargs_from_args
from train.experiments.pareto import (
    DEFAULT_METHODS,
    DEFAULT_PRESETS,
    DEFAULT_SEEDS,
    DEFAULT_WEIGHTS,
    ENV_FLAGS,
    ParetoGrid,
    jobs,
    markdown,
    pareto,
    pareto_methods,
)

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--presets", nargs="+", default=list(DEFAULT_PRESETS))
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS), choices=pareto_methods())
    parser.add_argument("--weights", nargs="+", type=float, default=list(DEFAULT_WEIGHTS),
                        help="force reward weights (>= 0)")
    parser.add_argument("--seeds", nargs="+", type=int, default=list(DEFAULT_SEEDS), help="training seeds")
    parser.add_argument("--timesteps", type=int, default=1_000_000, help="environment steps per run")
    parser.add_argument("--episodes", type=int, default=32, help="evaluation episodes")
    parser.add_argument("--eval-seed", type=int, default=0, help="evaluation seed list index")
    parser.add_argument("--jobs", type=int, default=2, help="trainings at a time")
    add_env_arguments(parser, only=ENV_FLAGS)
    parser.add_argument("--train-args", default="", metavar="ARGS",
                        help="further `coop-push train` flags for new runs, one quoted string")
    parser.add_argument("--bootstrap", type=int, default=2000, help="bootstrap replicates")
    parser.add_argument("--out", default="runs/pareto", help="output directory")
    parser.add_argument("--dry-run", action="store_true", help="list the trainings still to run")


def run(args: argparse.Namespace) -> int:
    try:
        grid = ParetoGrid(presets=args.presets, methods=args.methods, weights=args.weights, seeds=args.seeds,
                          timesteps=args.timesteps, env=env_kwargs_from_args(args),
                          train_args=shlex.split(args.train_args), episodes=args.episodes,
                          eval_seed=args.eval_seed, n_boot=args.bootstrap)
        if args.dry_run:
            todo = jobs(args.out, list(grid.presets), list(grid.methods), list(grid.weights), list(grid.seeds),
                        grid.timesteps, grid.env_flags, list(grid.train_args))
            for _, argv in todo:
                print("coop-push " + " ".join(shlex.quote(a) for a in argv))
            print(f"{len(todo)} trainings to run", file=sys.stderr)
            return 0
        res = pareto(args.out, grid, n_jobs=args.jobs)
    except (ValueError, RuntimeError) as e:
        print(f"coop-push pareto: error: {e}", file=sys.stderr)
        return 2
    print(markdown(res))
    print(f"written: {Path(args.out) / 'pareto.md'}, pareto.json, pareto.png "
          f"({res['wall_clock_s']['total']:.0f} s)")
    return 0
