"""``coop-push sweep``: a grid of trainings as Ray Tune trials, then the comparison reports
(:mod:`train.experiments.sweep`)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from baselines.policy import POLICY_NAMES
from train.config.methods import METHODS
from train.evaluation.splits import SPLITS
from train.experiments.sweep import DEFAULT_METHODS, SWEEP_FILE, plan, report, sweep
from train.learners.rllib.cluster import shutdown
from train.runs.checkpoint import is_run_dir

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS), metavar="METHOD",
                        help=f"methods of the grid, of {', '.join(METHODS)} (default "
                             f"{' '.join(DEFAULT_METHODS)})")
    parser.add_argument("--presets", nargs="+", default=["pressure", "paper"], metavar="PRESET",
                        help="friction presets of the grid (default pressure paper)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], metavar="SEED",
                        help="training seeds of the grid (default 0 1 2)")
    parser.add_argument("--timesteps", type=int, default=None,
                        help="environment steps per run (default: that of coop-push train / rllib)")
    parser.add_argument("--out", default=None, help="sweep directory (required unless --resume DIR)")
    parser.add_argument("--resume", nargs="?", const=True, default=None, metavar="DIR",
                        help="continue the sweep in DIR (or --out): finished trials are not run again")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to join (HOST:PORT, ray://HOST:PORT or auto); default: "
                             "an embedded local Ray")
    parser.add_argument("--max-failures", type=int, default=3,
                        help="retries of a failed trial, from its last checkpoint (default 3)")
    parser.add_argument("--env-args", default="",
                        help="env flags for every run, e.g. \"--max-cycles 300 --force-weight 1.0\"")
    parser.add_argument("--train-args", default="", help="further coop-push train flags for SB3 runs")
    parser.add_argument("--rllib-args", default="", help="further coop-push rllib flags for RLlib runs")
    parser.add_argument("--analytic", nargs="*", default=["pd-lp", "qp", "oracle"],
                        help="analytic policies in the reports besides the baseline")
    parser.add_argument("--episodes", type=int, default=32, help="evaluation episodes of the reports")
    parser.add_argument("--split", choices=SPLITS, default="id",
                        help="evaluation split of the reports (coop-push compare --split)")
    parser.add_argument("--no-report", action="store_true", help="train only, no comparison reports")
    parser.add_argument("--quiet", action="store_true", help="print less")


def _resume_specs(d: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    f = d / SWEEP_FILE
    if not f.is_file():
        hint = (" (it is a run directory: resume it with coop-push train/rllib --resume)"
                if is_run_dir(d) else "")
        raise ValueError(f"--resume {d}: not a sweep directory (expected the {SWEEP_FILE} written "
                         f"by coop-push sweep --out {d}){hint}")
    data = json.loads(f.read_text())
    return data["args"], data["trials"]


def run(args: argparse.Namespace) -> int:
    try:
        if args.resume is not None:
            d = Path(args.out if args.resume is True else args.resume)
            if args.resume is True and args.out is None:
                raise ValueError("--resume needs the sweep directory (--resume DIR or --out DIR)")
            saved, specs = _resume_specs(d)
            out = d
            kw = {**saved, "report": saved.get("report", True) and not args.no_report}
        else:
            if args.out is None:
                raise ValueError("--out DIR is required")
            out = Path(args.out)
            if (out / SWEEP_FILE).exists():
                raise ValueError(f"{out} already holds a sweep; use --resume {out} or another --out")
            if is_run_dir(out):
                raise ValueError(f"--out {out} is a run directory, not a sweep directory")
            kw = {"methods": args.methods, "presets": args.presets, "seeds": args.seeds,
                  "timesteps": args.timesteps, "train_args": shlex.split(args.train_args),
                  "rllib_args": shlex.split(args.rllib_args), "env_args": shlex.split(args.env_args),
                  "analytic": list(args.analytic), "episodes": int(args.episodes),
                  "split": args.split, "report": not args.no_report}
            bad = [a for a in kw["analytic"] if a not in POLICY_NAMES]
            if bad:
                raise ValueError(f"--analytic must be among {POLICY_NAMES}, got {bad}")
            specs = plan(kw["methods"], kw["presets"], kw["seeds"], out, kw["timesteps"],
                         kw["train_args"], kw["rllib_args"], kw["env_args"])
        try:
            import ray  # noqa: F401  # ray: optional (.[ray])
        except ImportError:
            raise ValueError("coop-push sweep needs ray[tune] (pip install coop-push[ray])") from None
        if not args.quiet:
            print(f"sweep: {len(specs)} trials -> {out}", file=sys.stderr, flush=True)
        summary = sweep(specs, out, kw, address=args.address, resume=args.resume is not None,
                        max_failures=args.max_failures, verbose=0 if args.quiet else 1)
    except ValueError as e:
        print(f"coop-push sweep: error: {e}", file=sys.stderr)
        return 2
    finally:
        shutdown()
    failed = [t for t in summary["trials"] if t["status"] != "finished"]
    print(f"sweep: {len(summary['trials']) - len(failed)}/{len(summary['trials'])} trials finished "
          f"in {summary['wall_clock_s']:.0f} s ({out / 'results.json'})", flush=True)
    for t in failed:
        print(f"  failed: {t['name']}: {t['error']}", file=sys.stderr)
    if kw.get("report", True):
        for p in report(specs, out, tuple(kw.get("analytic", ())), int(kw.get("episodes", 32)),
                        verbose=not args.quiet, split=kw.get("split", "id")):
            print(f"report: {p}")
    return 1 if failed else 0
