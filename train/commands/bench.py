"""``coop-push bench``: throughput of the environment, the batched core, the baseline policy and the
coordination solvers, optionally beside the peers (:mod:`train.bench.suite`); ``--profile`` its hot
spots; ``--train`` training throughput and time to the planner's tracking (:mod:`train.bench.training`).
Every table and JSON says which machine it ran on (:mod:`train.bench.machine`)."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from coop_env.config import add_env_arguments
from train.bench.peers import BENCH_INSTALL_HINT
from train.bench.profile import profile_report
from train.bench.suite import run_benchmarks
from train.bench.table import format_table
from train.config.settings import RECIPES, TrainConfig

__all__ = ["add_arguments", "run"]


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Send file descriptor 1 to 2 meanwhile (solver banners printed by C code, e.g. HiGHS'
    copyright line, would otherwise corrupt the ``--json`` output)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--peers", action="store_true",
                        help=f"also measure mpe2 simple_spread (v3 or v4) and VMAS transport "
                             f"(`{BENCH_INSTALL_HINT}`)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true",
                        help="tiny run for tests: 0.1 s per figure, B=256 unless --batch is given")
    parser.add_argument("--batch", type=int, default=None, help="batch size B (default 4096)")
    parser.add_argument("--seconds", type=float, default=None,
                        help="timed seconds per figure (default 1.0; --quick 0.1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of envs and random actions")
    parser.add_argument("--profile", action="store_true",
                        help="print cProfile hot spots of parallel_env.step, core.step and core.reset "
                             "instead")
    _add_train_bench_arguments(parser)


def run(args: argparse.Namespace) -> int:
    if getattr(args, "train", False):  # training throughput and time to the planner's tracking
        return _run_train(args)
    batch = args.batch if args.batch is not None else (256 if args.quick else 4096)
    seconds = args.seconds if args.seconds is not None else (0.1 if args.quick else 1.0)
    if batch < 1:
        print(f"coop-push bench: --batch must be a positive int, got {batch}", file=sys.stderr)
        return 2
    if not (math.isfinite(seconds) and seconds > 0):
        print(f"coop-push bench: --seconds must be positive, got {seconds}", file=sys.stderr)
        return 2
    if args.profile:
        print(profile_report(batch))
        return 0
    with _stdout_to_stderr():
        res = run_benchmarks(batch=batch, seconds=seconds, peers=args.peers, quick=args.quick,
                             verbose=True, seed=args.seed)
    if args.json:
        print(json.dumps(res, indent=1, default=float))
    else:
        print(format_table(res))
    return 0


def _add_train_bench_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``--train`` options of ``coop-push bench`` (the env flags come from ``coop_env.config``)."""
    g = parser.add_argument_group("training benchmark (--train)")
    g.add_argument("--train", action="store_true",
                   help="measure training throughput and time to the planner's tracking instead")
    g.add_argument("--recipes", nargs="+", choices=tuple(RECIPES), default=["fast"],
                   help="recipes to measure (default fast)")
    g.add_argument("--seeds", nargs="+", type=int, default=None,
                   help="training seeds (default 0 1 2 3 4; --quick: 0)")
    g.add_argument("--mode", choices=TrainConfig.MODES, default="centralized")
    g.add_argument("--max-steps", type=int, default=None,
                   help="environment steps per run at most (default 1000000; --quick 2048)")
    g.add_argument("--eval-freq", type=int, default=None,
                   help="evaluate every this many environment steps (default 10000)")
    g.add_argument("--eval-episodes", type=int, default=16, help="validation episodes (default 16)")
    g.add_argument("--curves", default=None, metavar="PNG",
                   help="train to --max-steps without stopping and plot the learning curves "
                        "(data in the same name with .json)")
    g.add_argument("--from-json", nargs="+", default=None, metavar="JSON",
                   help="no training: merge the recipes of earlier --curves JSON files (e.g. one "
                        "per recipe, measured in parallel) and write --curves from them")
    g.add_argument("--set", nargs="+", default=[], metavar="FIELD=VALUE",
                   help="change TrainConfig fields of every recipe, e.g. --set torch_threads=2 "
                        "n_epochs=4")
    g.add_argument("--runs-dir", default=None,
                   help="keep the run directories here (default: a temporary directory)")
    add_env_arguments(parser, only=("task", "preset", "f_max", "max_cycles", "force_weight"),
                      title="environment of the training benchmark")


def _run_train(args: argparse.Namespace) -> int:
    """``coop-push bench --train [--json]``: run, then print the table or the JSON."""
    for name in ("max_steps", "eval_freq"):
        v = getattr(args, name)
        if v is not None and v < 1:
            print(f"coop-push bench: --{name.replace('_', '-')} must be a positive int, got {v}",
                  file=sys.stderr)
            return 2
    # torch and SB3 only for --train: the simulator's own benchmarks run without them in the process
    from train.bench.training import format_train_table, merge_results, plot_curves, run_train_bench

    try:
        if args.from_json:
            if not args.curves:
                raise ValueError("--from-json needs --curves PNG (where to write the merged plot)")
            res = merge_results([json.loads(Path(p).read_text()) for p in args.from_json])
            plot_curves(res, Path(args.curves))
        else:
            res = run_train_bench(args)
    except ValueError as e:
        print(f"coop-push bench: error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(res, indent=1, default=float) if args.json else format_train_table(res))
    return 0
