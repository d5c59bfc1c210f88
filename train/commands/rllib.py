"""``coop-push rllib``: RLlib PPO (Ray) on the PettingZoo env (:mod:`train.learners.rllib`), locally or
on a Ray cluster (``--address``), every setting a flag generated from
:class:`train.config.settings.RLlibConfig`; ``--resume DIR`` continues a run."""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
from pathlib import Path

from train.config.flags import add_training_arguments, configs_from_args
from train.config.methods import method_of
from train.learners.rllib.cluster import connect, shutdown
from train.learners.rllib.training import train
from train.runs.run_dir import default_run_dir, resume_run

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_training_arguments(parser, "rllib")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to join (HOST:PORT, ray://HOST:PORT or auto); default: "
                             "an embedded local Ray on 127.0.0.1")


def run(args: argparse.Namespace) -> int:
    try:
        if args.resume:
            r = resume_run(args.resume, "rllib")
            cfg, out, tc = r.env_config, r.path, r.settings
            if getattr(args, "timesteps", None) is not None:
                tc = dataclasses.replace(tc, timesteps=int(args.timesteps))
        else:
            cfg, tc = configs_from_args(args, "rllib")
            out = Path(args.out or default_run_dir(method_of(tc), cfg, tc.seed))
            if (out / "config.json").exists():
                raise ValueError(f"{out} already holds a run; use --resume {out} or another --out")
        try:
            import ray  # noqa: F401  # ray: optional (.[ray])
        except ImportError:
            raise ValueError("coop-push rllib needs ray[rllib] (pip install coop-push[ray])") from None
        connect(args.address, quiet=args.quiet)
        res = train(cfg, tc, out, resume=bool(args.resume), verbose=0 if args.quiet else 1)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"coop-push rllib: error: {e}", file=sys.stderr)
        return 2
    finally:
        shutdown()
    if res.get("interrupted"):
        return 128 + int(res.get("signal") or signal.SIGINT)
    return 0
