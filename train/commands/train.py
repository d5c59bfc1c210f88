"""``coop-push train``: PPO with Stable-Baselines3 (:mod:`train.learners.sb3.training`), every setting
a flag generated from :class:`train.config.settings.TrainConfig`; ``--resume DIR`` continues a run."""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
from pathlib import Path

from train.config.flags import add_training_arguments, configs_from_args
from train.config.methods import method_of
from train.learners.sb3.training import train
from train.runs.run_dir import default_run_dir, resume_run

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_training_arguments(parser, "sb3")


def run(args: argparse.Namespace) -> int:
    try:
        if args.resume:
            r = resume_run(args.resume, "sb3")
            tc = r.settings
            if getattr(args, "timesteps", None) is not None:
                tc = dataclasses.replace(tc, timesteps=int(args.timesteps))
            res = train(r.env_config, tc, r.path, resume=True, progress_bar=not args.no_progress,
                        verbose=0 if args.quiet else 1)
        else:
            cfg, tc = configs_from_args(args, "sb3")
            out = Path(args.out or default_run_dir(method_of(tc), cfg, tc.seed))
            if (out / "config.json").exists():
                raise ValueError(f"{out} already holds a run; use --resume {out} or another --out")
            res = train(cfg, tc, out, progress_bar=not args.no_progress, verbose=0 if args.quiet else 1)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"coop-push train: error: {e}", file=sys.stderr)
        return 2
    if res.get("interrupted"):
        return 128 + int(res.get("signal") or signal.SIGINT)  # 130 SIGINT, 143 SIGTERM
    return 0
