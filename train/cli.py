"""``coop-push`` command line: one subcommand per module, imported lazily (torch only when used).

Each subcommand module defines ``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("train.experiments.demo", "the main job: baseline, ablations and brief PPO, evaluated and reported"),
    "check": ("train.commands.check", "run the PettingZoo and Gymnasium API checkers on a configuration"),
    "render": ("train.commands.render", "write a short video (gif/mp4) of a random or zero policy"),
    "bench": ("train.bench.ours", "throughput benchmarks (env, batched core, coordination, peers)"),
    "reproduce": ("baselines.reproduce", "the paper's Section IV reproduction (figures, summary)"),
    "evaluate": ("train.evaluation.protocol", "evaluate a policy on the fixed evaluation seeds"),
    "train": ("train.learners.sb3.training", "train PPO (shared, centralized, ctde; --residual)"),
    "compare": ("train.reports.compare", "compare run directories against the baseline (table, plots)"),
    "pareto": ("train.experiments.pareto", "sweep the force weight: tracking vs force of the learned methods"),
    "rllib": ("train.learners.rllib.training", "train RLlib PPO (shared, independent) locally or on a Ray cluster"),
    "sweep": ("train.experiments.sweep", "a grid of trainings as Ray Tune trials, then the comparison report"),
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="coop-push", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        if only is None or only == name:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    cmd = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(cmd if cmd in COMMANDS else "")
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    return int(importlib.import_module(COMMANDS[args.command][0]).run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
