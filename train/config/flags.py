"""The training commands' flags, generated from the settings' fields (one flag per field).

``--n-envs`` sets ``n_envs``; booleans are ``--residual/--no-residual``; the help of a flag is the
field's docstring and default. A flag that is not given stays out of the namespace, so the recipe's
(or the settings class's) value is kept. :func:`add_training_arguments` gives ``coop-push train``
(SB3) and ``coop-push rllib`` their flags: the settings, the environment (generated from
``coop_env.config``) and the run directory; sweeps parse a trial's flags with the same parser.

Deprecated spellings of earlier versions still work and print a warning (:data:`DEPRECATED`).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import sys
import textwrap
from typing import Any

from coop_env import EnvConfig
from coop_env.config import add_env_arguments, env_config_from_args
from train.config.methods import FRAMEWORKS, method
from train.config.settings import (
    ACTIONS,
    ACTIVATIONS,
    CRITIC_STATES,
    LR_SCHEDULES,
    RECIPES,
    PPOSettings,
    RLlibConfig,
    TrainConfig,
)

__all__ = ["field_docs", "add_settings_arguments", "settings_from_args", "add_training_arguments",
           "configs_from_args", "markdown_table", "DEPRECATED"]

#: field -> spellings of earlier versions (RLlib's ``--lr`` and ``--num-epochs``)
DEPRECATED: dict[str, tuple[str, ...]] = {"learning_rate": ("--lr",), "n_epochs": ("--num-epochs",)}


def field_docs(cls: type = TrainConfig) -> dict[str, str]:
    """Field name -> its docstring (the string literal right after the field, in ``cls`` or the
    class it overrides the field of), one line."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body  # type: ignore[attr-defined]
        for a, b in zip(body, body[1:], strict=False):
            if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                    and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
                docs[a.target.id] = " ".join(b.value.value.split())
    return docs


def _list_of_ints(s: str) -> list[int]:
    try:
        return [int(x) for x in s.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma separated ints, got {s!r}") from exc


def _float_or_none(s: str) -> float | None:
    return None if s.strip().lower() == "none" else float(s)


class _Deprecated(argparse.Action):
    """Stores like the field's flag and says which spelling replaces this one."""

    def __init__(self, *args: Any, new: str, convert: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.new, self.convert = new, convert

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"warning: {option_string} is deprecated; use {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, self.convert(values))


def add_settings_arguments(parser: argparse.ArgumentParser, cls: type[PPOSettings] = TrainConfig,
                           exclude: tuple[str, ...] = (), title: str | None = None) -> None:
    """One flag per field of ``cls`` (and ``--recipe`` for :class:`TrainConfig`)."""
    g = parser.add_argument_group(title or f"training configuration ({cls.__name__})")
    docs = field_docs(cls)
    S = argparse.SUPPRESS
    if issubclass(cls, TrainConfig) and "recipe" not in exclude:
        g.add_argument("--recipe", choices=tuple(RECIPES), default=S,
                       help="base recipe the other flags change: fast (massively parallel, the "
                            "default), fast-overlap (fast with --overlap) or legacy (16 envs x "
                            "256 steps, 10 epochs)")
    if "method" not in exclude:
        g.add_argument("--method", default=S, metavar="NAME",
                       help="a learned method by name (train.config.methods.METHODS, e.g. centralized-wrench): "
                            "its mode, action, residual and settings; the other flags given change them")
    choices = {"mode": cls.MODES, "action": ACTIONS, "activation": ACTIVATIONS, "critic_state": CRITIC_STATES,
               "lr_schedule": LR_SCHEDULES}
    default = cls()
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        flag = "--" + f.name.replace("_", "-")
        d = getattr(default, f.name)
        shown = ",".join(map(str, d)) if isinstance(d, list) else d
        help_ = f"{docs.get(f.name, '')} (default {shown})"
        if isinstance(d, bool):
            g.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=S, help=help_)
            continue
        typ: Any = {int: int, float: float, str: str, list: _list_of_ints}.get(type(d), _float_or_none)
        metavar = None if f.name in choices else f.name.split("_")[-1].upper()
        g.add_argument(flag, dest=f.name, type=typ, choices=choices.get(f.name), default=S,
                       metavar=metavar, help=help_)
        for old in DEPRECATED.get(f.name, ()):
            g.add_argument(old, dest=f.name, action=_Deprecated, new=flag, convert=typ, default=S,
                           metavar=metavar, help=S)


def settings_from_args(args: argparse.Namespace, cls: type[PPOSettings] = TrainConfig,
                       **overrides: Any) -> PPOSettings:
    """Settings of ``cls`` (for :class:`TrainConfig`: of ``--recipe``, default fast) with the
    settings of ``--method`` if given, then the flags given, then ``overrides``."""
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)}
    if getattr(args, "method", None) is not None:
        m = method(args.method)
        if m.framework != cls.framework:
            raise ValueError(f"method {m.name!r} is trained by coop-push {m.command}, not by these flags "
                             f"({cls.__name__})")
        given = {**m.fields(), **given}
    if issubclass(cls, TrainConfig):
        return cls.recipe(getattr(args, "recipe", "fast"), **{**given, **overrides})
    return cls(**{**given, **overrides})


def add_training_arguments(parser: argparse.ArgumentParser, framework: str) -> None:
    """The flags of the command that trains ``framework``'s runs: settings, environment, run."""
    fw = FRAMEWORKS[framework]
    add_settings_arguments(parser, fw.settings)
    add_env_arguments(parser)
    g = parser.add_argument_group("run")
    g.add_argument("--out", default=None,
                   help=f"run directory (default runs/{fw.prefix}MODE...-TASK-PRESET-sSEED, the method's name)")
    g.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR to its stored total number of steps (or to --timesteps)")
    if framework == "sb3":
        g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--quiet", action="store_true", help="print less")


def configs_from_args(args: argparse.Namespace, framework: str) -> tuple[EnvConfig, PPOSettings]:
    """``(EnvConfig, settings)`` of :func:`add_training_arguments`' flags; ``ValueError`` if invalid."""
    return env_config_from_args(args), settings_from_args(args, FRAMEWORKS[framework].settings)


def markdown_table() -> str:
    """Every training setting as a markdown table (for the README): its flag, its default in
    ``coop-push train`` (recipe ``fast``), the ``legacy`` recipe's value where it differs, its
    default in ``coop-push rllib``, and its meaning; the shared PPO settings first, then SB3's own,
    then RLlib's own (an empty cell: the command has no such flag)."""
    sb3, legacy, rllib = TrainConfig(), TrainConfig.recipe("legacy"), RLlibConfig()
    docs_sb3, docs_rllib = field_docs(TrainConfig), field_docs(RLlibConfig)
    names = [f.name for f in dataclasses.fields(TrainConfig)]
    names += [f.name for f in dataclasses.fields(RLlibConfig) if f.name not in names]
    rows = ["| flag | `train` (`fast`) | `legacy` | `rllib` | meaning |", "|---|---|---|---|---|"]

    def show(obj: Any, name: str) -> str:
        if not hasattr(obj, name):
            return ""
        v = getattr(obj, name)
        return ",".join(map(str, v)) if isinstance(v, list) else str(v)

    for name in names:
        d, g = show(sb3, name), show(legacy, name)
        a, b = docs_sb3.get(name), docs_rllib.get(name)
        meaning = a or b if not (a and b and a != b) else f"train: {a}; rllib: {b}"
        meaning = meaning.replace("|", "\\|")  # a norm's bars would end the cell
        rows.append(f"| `--{name.replace('_', '-')}` | {d} | {g if g != d else ''} | {show(rllib, name)} | "
                    f"{meaning} |")
    return "\n".join(rows)
