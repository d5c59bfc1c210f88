"""The learned methods, one table: each method's one name and what follows from it.

A method is ``MODE[-wrench][-residual]`` for Stable-Baselines3 (``coop-push train``) and
``rllib-MODE`` for RLlib (``coop-push rllib``). The name is the same everywhere: the command-line
flags that select it (:attr:`Method.flags`), the run directories (:func:`run_name`: ``coop-push
train``'s default ``runs/METHOD-TASK-PRESET-sSEED``, the sweep's ``PRESET/METHOD-sSEED``, the Pareto
front's ``PRESET/METHOD-fW-sSEED``), the method column of the reports and the algorithm of the
marl-eval JSON (:meth:`Method.label`: ``METHOD``, or ``METHOD-fW`` for a run trained with a force
weight ``W`` other than the default). A run directory names its method through its
``config.json`` (:func:`method_of`), so every run, also one written before this table, is named the
same way.

:data:`FRAMEWORKS` tells the learners apart by the ``framework`` stored in ``config.json``: the
command that trains (and resumes) its runs and its settings class. :data:`METHODS` is keyed by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from coop_env.config import DEFAULT_REWARD_WEIGHTS
from train.config.settings import ACTIONS, PPOSettings, RLlibConfig, TrainConfig, stored_framework

__all__ = ["Framework", "FRAMEWORKS", "Method", "METHODS", "method", "method_of", "framework_of", "run_name"]


@dataclass(frozen=True)
class Framework:
    """A learner, as ``config.json["training"]["framework"]`` names it."""

    name: str
    command: str  # the coop-push command that trains and resumes its runs
    settings: type[PPOSettings]
    prefix: str  # of its method names


FRAMEWORKS: dict[str, Framework] = {
    "sb3": Framework("sb3", "train", TrainConfig, ""),
    "rllib": Framework("rllib", "rllib", RLlibConfig, "rllib-"),
}


@dataclass(frozen=True)
class Method:
    """One learned method: framework, mode, what the policy outputs, residual or not."""

    framework: str
    mode: str
    action: str = "finger"
    residual: bool = False

    @property
    def name(self) -> str:
        """``MODE[-wrench][-residual]`` (with the framework's prefix, ``rllib-`` for RLlib)."""
        return (f"{FRAMEWORKS[self.framework].prefix}{self.mode}"
                f"{'-wrench' if self.action == 'wrench' else ''}{'-residual' if self.residual else ''}")

    @property
    def command(self) -> str:
        """The ``coop-push`` command that trains it."""
        return FRAMEWORKS[self.framework].command

    @property
    def flags(self) -> tuple[str, ...]:
        """The flags of :attr:`command` that select this method."""
        return (("--mode", self.mode) + (("--action", self.action) if self.action != "finger" else ())
                + (("--residual",) if self.residual else ()))

    def label(self, env_config: dict[str, Any] | None = None) -> str:
        """The name in reports and marl-eval files: :attr:`name`, with ``-fW`` when the run's
        ``env_config`` has a force weight ``W`` other than the default."""
        weights = (env_config or {}).get("reward_weights") or {}
        w = weights.get("force", DEFAULT_REWARD_WEIGHTS["force"])
        return self.name if w == DEFAULT_REWARD_WEIGHTS["force"] else f"{self.name}-f{w:g}"


def _methods() -> list[Method]:
    out = [Method("sb3", m, a, r) for m in TrainConfig.MODES for a in ACTIONS for r in (False, True)
           if a == "finger" or m == "centralized"]
    return out + [Method("rllib", m) for m in RLlibConfig.MODES]


#: every learned method by name: the SB3 methods, then RLlib's
METHODS: dict[str, Method] = {m.name: m for m in _methods()}


def method(name: str) -> Method:
    """The method called ``name``; ``ValueError`` listing the names otherwise."""
    if name not in METHODS:
        raise ValueError(f"method must be one of {tuple(METHODS)}, got {name!r}")
    return METHODS[name]


def framework_of(training: dict[str, Any] | PPOSettings) -> str:
    """The framework of a ``config.json["training"]`` entry (none stored: ``coop-push train``)."""
    if isinstance(training, PPOSettings):
        return training.framework
    fw = stored_framework(training)
    if fw not in FRAMEWORKS:
        raise ValueError(f"framework must be one of {tuple(FRAMEWORKS)}, got {fw!r}")
    return fw


def method_of(training: dict[str, Any] | PPOSettings) -> Method:
    """The method of a ``config.json["training"]`` entry or of settings (runs written before the
    ``action`` existed trained finger actions)."""
    get = training.get if isinstance(training, dict) else lambda k, d=None: getattr(training, k, d)
    action = get("action") or "finger"
    if action not in ACTIONS:
        raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
    return method(Method(framework_of(training), get("mode"), action, bool(get("residual", False))).name)


def run_name(m: Method, seed: int, task: str | None = None, preset: str | None = None,
             force_weight: float | None = None) -> str:
    """A run directory's name: ``METHOD[-TASK-PRESET][-fW]-sSEED``."""
    parts = [m.name, *(x for x in (task, preset) if x is not None)]
    if force_weight is not None:
        parts.append(f"f{force_weight:g}")
    return "-".join([*parts, f"s{seed}"])
