"""``coop-push`` command line: one subcommand per module, imported lazily (torch only when used).

The subcommand ``NAME`` is the module ``train.commands.NAME``, which defines
``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from types import ModuleType

from coop_env.plugins import PluginError

#: subcommand -> one-line help; each lives in ``train.commands.<name>`` (imported only when used)
COMMANDS: dict[str, str] = {
    "demo": "the main job: baseline, ablations and brief PPO, evaluated and reported",
    "check": "run the PettingZoo and Gymnasium API checkers on a configuration",
    "render": "write a short video (gif/mp4) of a random or zero policy",
    "bench": "throughput benchmarks (env, batched core, coordination, peers; --train: training)",
    "reproduce": "the paper's Section IV reproduction (figures, summary)",
    "evaluate": "evaluate a policy on the fixed evaluation seeds",
    "train": "train PPO (shared, centralized, ctde; --residual)",
    "compare": "compare run directories against the baseline (table, plots)",
    "pareto": "sweep the force weight: tracking vs force of the learned methods",
    "rllib": "train RLlib PPO (shared, independent) locally or on a Ray cluster",
    "sweep": "a grid of trainings as Ray Tune trials, then the comparison report",
}


def command_module(name: str) -> ModuleType:
    """The module of subcommand ``name`` (``add_arguments(parser)``, ``run(args) -> int``), imported
    on first use so that a command pays only for its own imports (torch, Ray, ...)."""
    return importlib.import_module(f"train.commands.{name}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``coop-push`` parser (``only``: add the flags of that subcommand alone)."""
    parser = argparse.ArgumentParser(prog="coop-push", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_ in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        if only is None or only == name:
            command_module(name).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``coop-push ARGV``; returns the exit code (2 for a plugin that fails to load, with its
    message: ``coop_env.plugins``)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    cmd = next((a for a in argv if not a.startswith("-")), None)
    try:
        parser = build_parser(cmd if cmd in COMMANDS else "")
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        return int(command_module(args.command).run(args) or 0)
    except PluginError as exc:
        print(f"coop-push: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
