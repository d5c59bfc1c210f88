"""The learned methods, one table: each method's one name and what follows from it.

A method is ``MODE[-wrench][-residual]`` for Stable-Baselines3 (``coop-push train``),
``rllib-MODE`` for RLlib (``coop-push rllib``) and ``benchmarl-ALGORITHM`` for a BenchMARL experiment
(trained by BenchMARL's own command line, read by ``coop-push compare`` and ``evaluate``; ALGORITHM is
BenchMARL's name, e.g. ``benchmarl-coop_mappo`` for the shipped MAPPO recipe, ``benchmarl-mappo`` for
BenchMARL's own MAPPO), or a registered variant of one of them that fixes more settings under a name
of its own (:func:`register_method`; ``shared-lstm`` and ``centralized-lstm``: those modes with an LSTM
policy, ``recurrent``; ``shared-lstm-lin`` and ``centralized-lstm-lin``: the same with
``lr_schedule="linear"``). The name is the same everywhere: the command-line flags that select it
(:attr:`Method.flags`, or ``--method NAME``), the run directories (:func:`run_name`:
``coop-push train``'s default ``runs/METHOD-TASK-PRESET-sSEED``, the sweep's ``PRESET/METHOD-sSEED``,
the Pareto front's ``PRESET/METHOD-fW-sSEED``), the method column of the reports and the algorithm
of the marl-eval JSON (:meth:`Method.label`: ``METHOD``, or ``METHOD-fW`` for a run trained with a
force weight ``W`` other than the default, then ``-mem`` for a run with memory channels). A run
directory names its method through its ``config.json`` (:func:`method_of`: the registered method
whose settings it has, the most specific one, else ``MODE[-wrench][-residual]``), so every run,
also one written before this table, is named the same way.

:data:`FRAMEWORKS` tells the learners apart by the ``framework`` stored in ``config.json``: the
command that trains (and resumes) its runs (none for BenchMARL: its methods are its algorithms,
not listed in :data:`METHODS`) and its settings class. :data:`METHODS` is keyed by name
(a :class:`coop_env.registry.Registry`: reading it loads the installed plugins, ``coop_env.plugins``).
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass, field
from typing import Any

from coop_env.config import DEFAULT_REWARD_WEIGHTS
from coop_env.registry import Registry
from train.config.settings import (
    ACTIONS,
    RECURRENT_MODES,
    BenchMARLSettings,
    PPOSettings,
    RLlibConfig,
    TrainConfig,
    stored_framework,
)

__all__ = ["Framework", "FRAMEWORKS", "Method", "METHODS", "register_method", "method", "method_of",
           "framework_of", "run_name"]


@dataclass(frozen=True)
class Framework:
    """A learner, as ``config.json["training"]["framework"]`` names it."""

    name: str
    command: str | None  # the coop-push command that trains and resumes its runs (None: trained elsewhere)
    settings: type[PPOSettings] | type[BenchMARLSettings]
    prefix: str  # of its method names


FRAMEWORKS: dict[str, Framework] = {
    "sb3": Framework("sb3", "train", TrainConfig, ""),
    "rllib": Framework("rllib", "rllib", RLlibConfig, "rllib-"),
    "benchmarl": Framework("benchmarl", None, BenchMARLSettings, "benchmarl-"),
}

#: settings a method cannot fix: its own fields (mode, action, residual) and what each run sets
NOT_METHOD_SETTINGS = ("mode", "action", "residual", "seed", "timesteps")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def _base_name(framework: str, mode: str, action: str, residual: bool) -> str:
    return (f"{FRAMEWORKS[framework].prefix}{mode}{'-wrench' if action == 'wrench' else ''}"
            f"{'-residual' if residual else ''}")


def _flag_args(key: str, value: Any) -> tuple[str, ...]:
    """The command-line flag of setting ``key`` = ``value``, as :mod:`train.config.flags` parses it."""
    flag = "--" + key.replace("_", "-")
    if isinstance(value, bool):
        return (flag if value else "--no-" + key.replace("_", "-"),)
    if isinstance(value, (list, tuple)):
        return flag, ",".join(map(str, value))
    return flag, "none" if value is None else str(value)


def _json(value: Any) -> Any:
    return json.loads(json.dumps(value))


@dataclass(frozen=True)
class Method:
    """One learned method: framework, mode, what the policy outputs, residual or not, and for a
    registered variant the other settings it fixes (``settings``: fields of the framework's settings
    class, not :data:`NOT_METHOD_SETTINGS`) under its own ``name``; without settings the name is
    ``MODE[-wrench][-residual]`` (with the framework's prefix, ``rllib-`` for RLlib)."""

    framework: str
    mode: str
    action: str = "finger"
    residual: bool = False
    settings: dict[str, Any] = field(default_factory=dict, hash=False)
    name: str = ""

    def __post_init__(self) -> None:
        if self.framework not in FRAMEWORKS:
            raise ValueError(f"framework must be one of {tuple(FRAMEWORKS)}, got {self.framework!r}")
        base = _base_name(self.framework, self.mode, self.action, self.residual)
        if not isinstance(self.settings, dict):
            raise TypeError(f"Method settings must be a dict of settings fields, got {type(self.settings).__name__}")
        if not self.settings:
            if self.name not in ("", base):
                raise ValueError(f"a method without settings of its own is called {base!r}, got name {self.name!r} "
                                 "(give it settings, or use that name)")
            object.__setattr__(self, "name", base)
        elif not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise ValueError(f"a method with settings needs a name of letters, digits, '.', '_' and '-' "
                             f"(it names run directories), got {self.name!r}")
        object.__setattr__(self, "settings", self._checked_settings())

    def fields(self) -> dict[str, Any]:
        """The settings this method sets: mode (action, residual where the framework has them) and
        :attr:`settings`."""
        cls = FRAMEWORKS[self.framework].settings
        own = {f.name for f in dataclasses.fields(cls)}
        out: dict[str, Any] = {"mode": self.mode}
        for key, value, default in (("action", self.action, "finger"), ("residual", self.residual, False)):
            if key in own:
                out[key] = value
            elif value != default:
                raise ValueError(f"{cls.__name__} has no {key!r}: a {self.framework} method has {key}={default!r}")
        return {**out, **self.settings}

    def _checked_settings(self) -> dict[str, Any]:
        cls = FRAMEWORKS[self.framework].settings
        names = [f.name for f in dataclasses.fields(cls) if f.name not in NOT_METHOD_SETTINGS]
        bad = sorted(set(self.settings) - set(names))
        if bad:
            raise ValueError(f"method {self.name!r}: settings {bad} are not settings a method fixes; allowed "
                             f"{names}")
        made, default = cls(**self.fields()), cls()  # ValueError naming a bad value
        out = {k: getattr(made, k) for k in self.settings}
        if out and all(_json(v) == _json(getattr(default, k)) for k, v in out.items()):
            raise ValueError(f"method {self.name!r}: settings {out} are {cls.__name__}'s defaults, so every "
                             f"default {_base_name(self.framework, self.mode, self.action, self.residual)!r} "
                             "run would be named after it")
        return out

    @property
    def command(self) -> str | None:
        """The ``coop-push`` command that trains it (``None``: trained outside coop-push)."""
        return FRAMEWORKS[self.framework].command

    @property
    def flags(self) -> tuple[str, ...]:
        """The flags of :attr:`command` that select this method (``--method NAME`` does the same)."""
        return (("--mode", self.mode) + (("--action", self.action) if self.action != "finger" else ())
                + (("--residual",) if self.residual else ())
                + tuple(a for k, v in self.settings.items() for a in _flag_args(k, v)))

    def matches(self, framework: str, get: Any) -> bool:
        """Whether ``framework``'s settings read by ``get(key, default)`` are this method's."""
        return (framework == self.framework and get("mode") == self.mode
                and (get("action") or "finger") == self.action and bool(get("residual", False)) == self.residual
                and all(_json(get(k)) == _json(v) for k, v in self.settings.items()))

    def label(self, env_config: dict[str, Any] | None = None, training: dict[str, Any] | None = None) -> str:
        """The name in reports and marl-eval files: :attr:`name`, with ``-fW`` when the run's
        ``env_config`` has a force weight ``W`` other than the default (``-fWtoV`` with either weight
        when the training moves it to ``V``, ``final_force_weight``), ``-KEYW`` for each other reward
        weight ``KEY`` (``pos``, ``termination``, ``theta``) other than the default, ``-xW`` when its ``training``
        settings shape the reward with an excess-force weight ``W`` (``excess_weight``), ``-qW`` with a
        quadratic position-error weight ``W`` (``pos_sq_weight``), ``-smoothC`` when
        the loss has the temporal smoothness term at ``C`` (``smooth_coef``), then ``-mem``
        when it has memory channels on (``memory``; runs that differ only in the channels' options
        share a label)."""
        cfg = env_config or {}
        rw = cfg.get("reward_weights") or {}
        w = rw.get("force", DEFAULT_REWARD_WEIGHTS["force"])
        out = self.name if w == DEFAULT_REWARD_WEIGHTS["force"] else f"{self.name}-f{w:g}"
        w1 = (training or {}).get("final_force_weight")
        out += "" if w1 is None else (f"-f{w:g}" if out == self.name else "") + f"to{w1:g}"
        out += "".join(f"-{k}{rw[k]:g}" for k in sorted(rw)
                       if k != "force" and rw[k] != DEFAULT_REWARD_WEIGHTS[k])
        x = (training or {}).get("excess_weight") or 0.0
        out += f"-x{x:g}" if x else ""
        q = (training or {}).get("pos_sq_weight") or 0.0
        out += f"-q{q:g}" if q else ""
        c = (training or {}).get("smooth_coef") or 0.0
        out += f"-smooth{c:g}" if c else ""
        return out + ("-mem" if any(v not in (None, False) for v in (cfg.get("memory") or {}).values()) else "")


def _methods() -> list[Method]:
    out = [Method("sb3", m, a, r) for m in TrainConfig.MODES for a in ACTIONS for r in (False, True)
           if a == "finger" or m == "centralized"]
    return out + [Method("rllib", m) for m in RLlibConfig.MODES]


#: every learned method by name: the SB3 methods, then RLlib's, then the registered ones
METHODS: Registry[Method] = Registry("method", Method)


def register_method(m: Method, replace: bool = False) -> Method:
    """Add a learned method (a variant with ``settings`` and a ``name``): ``--method NAME`` of its
    command, the sweeps, the Pareto front, the run directories and the reports then know it (in this
    process; in every process when called by an installed plugin, ``coop_env.plugins``). Two methods
    with the same settings would name the same runs: ``ValueError``."""
    if isinstance(m, Method):
        twin = next((o for o in METHODS.values() if o.name != m.name and o.framework == m.framework
                     and o.fields() == m.fields()), None)
        if twin is not None:
            raise ValueError(f"method {m.name!r} has the settings of method {twin.name!r}")
    return METHODS.register(m, replace)


for _m in _methods():
    register_method(_m)
#: the recurrent variants: an LSTM policy (sb3-contrib's RecurrentPPO, ``recurrent``) per finger or centralized
#: and the same with the learning rate falling linearly to 0 over the run (``lr_schedule``), its own name in reports
for _mode in RECURRENT_MODES:
    _lstm = {"recurrent": True, "fast_update": False}
    register_method(Method("sb3", _mode, settings=_lstm, name=f"{_mode}-lstm"))
    register_method(Method("sb3", _mode, settings={**_lstm, "lr_schedule": "linear"}, name=f"{_mode}-lstm-lin"))


def method(name: str) -> Method:
    """The method called ``name``; ``ValueError`` listing the names otherwise."""
    return METHODS[METHODS.check(name, "method")]


def framework_of(training: dict[str, Any] | PPOSettings) -> str:
    """The framework of a ``config.json["training"]`` entry (none stored: ``coop-push train``)."""
    if isinstance(training, PPOSettings):
        return training.framework
    fw = stored_framework(training)
    if fw not in FRAMEWORKS:
        raise ValueError(f"framework must be one of {tuple(FRAMEWORKS)}, got {fw!r}")
    return fw


def method_of(training: dict[str, Any] | PPOSettings) -> Method:
    """The method of a ``config.json["training"]`` entry or of settings: the registered method with
    settings whose settings it has (the most specific one; ties: the first registered), else
    ``MODE[-wrench][-residual]`` (runs written before the ``action`` existed trained finger actions)."""
    get = training.get if isinstance(training, dict) else lambda k, d=None: getattr(training, k, d)
    action = get("action") or "finger"
    if action not in ACTIONS:
        raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
    fw = framework_of(training)
    if FRAMEWORKS[fw].command is None:  # trained outside coop-push: its methods are its algorithms
        return Method(fw, get("mode"))
    variants = [m for m in METHODS.values() if m.settings and m.matches(fw, get)]
    if variants:
        return max(variants, key=lambda m: len(m.settings))
    return method(_base_name(fw, get("mode"), action, bool(get("residual", False))))


def run_name(m: Method, seed: int, task: str | None = None, preset: str | None = None,
             force_weight: float | None = None) -> str:
    """A run directory's name: ``METHOD[-TASK-PRESET][-fW]-sSEED``."""
    parts = [m.name, *(x for x in (task, preset) if x is not None)]
    if force_weight is not None:
        parts.append(f"f{force_weight:g}")
    return "-".join([*parts, f"s{seed}"])
