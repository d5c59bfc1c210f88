"""Configuration keywords shared by ``parallel_env``, ``env``, ``gymnasium.make`` and the batched
core, with validation (unknown keys and bad values raise ``ValueError`` naming the argument).

One source: each field of :class:`EnvConfig` carries, in its ``metadata``, the keyword it comes
from, the keyword's default, its type, its allowed values and a one-line help (:class:`Keyword`).
:func:`make_config` validates from these specs, :data:`DEFAULTS` and :data:`FIELDS` are derived
from them, and :func:`add_env_arguments` / :func:`env_config_from_args` generate the environment
flags of every ``coop-push`` command from them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import numbers
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .geometry import Body, Grasp, make_body, make_grasp, paper_triangle
from .layout import MEMORY_CHANNELS, UNBOUNDED_FORCE_SCALE
from .presets import PRESET_REGISTRY, PRESETS
from .trajectories import TASK_REGISTRY, TASKS

DEFAULT_REWARD_WEIGHTS = {"pos": 1.0, "theta": 0.5, "force": 0.2, "termination": 20.0}
DEFAULT_TERMINATION = {"pos": 0.5, "theta": 1.5}
RENDER_MODES = ("human", "rgb_array")
ACTION_MODES = ("normalized", "force")

__all__ = ["EnvConfig", "Keyword", "make_config", "DEFAULTS", "FIELDS", "add_env_arguments",
           "env_kwargs_from_args", "env_config_from_args", "keyword_table", "DEFAULT_REWARD_WEIGHTS",
           "DEFAULT_TERMINATION", "RENDER_MODES", "ACTION_MODES"]


# ---------------------------------------------------------------------------- value checks
def _is_bool(x: Any) -> bool:
    return isinstance(x, bool) or type(x).__name__ == "bool_"


def _positive(name: str, x: Any, allow_none: bool = False) -> float | None:
    if x is None and allow_none:
        return None
    if _is_bool(x) or not isinstance(x, numbers.Real) or not math.isfinite(x) or x <= 0:
        extra = " or None" if allow_none else ""
        raise ValueError(f"{name} must be a positive finite number{extra}, got {x!r}")
    return float(x)


def _int(name: str, x: Any, lo: int, hi: float = math.inf) -> int:
    if _is_bool(x) or not isinstance(x, numbers.Integral) or not lo <= x <= hi:
        rng = f"an int >= {lo}" if hi == math.inf else f"an int in [{lo}, {int(hi)}]"
        raise ValueError(f"{name} must be {rng}, got {x!r}")
    return int(x)


def _flag(name: str, x: Any) -> bool:
    if not _is_bool(x):
        raise ValueError(f"{name} must be True or False, got {x!r}")
    return bool(x)


def _weights(name: str, given: Any, defaults: dict[str, float]) -> dict[str, float]:
    if not isinstance(given, dict):
        raise ValueError(f"{name} must be a dict with keys {sorted(defaults)}, got {given!r}")
    unknown = set(given) - set(defaults)
    if unknown:
        raise ValueError(f"{name}: unknown keys {sorted(unknown)}; allowed {sorted(defaults)}")
    out = dict(defaults)
    for k, v in given.items():
        if _is_bool(v) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{name}[{k!r}] must be a non-negative number, got {v!r}")
        out[k] = float(v)
    return out


def _choice(name: str, x: Any, choices: tuple, allow_none: bool = False) -> Any:
    if (x is None and allow_none) or x in choices:
        return x
    raise ValueError(f"{name} must be one of {choices}{' or None' if allow_none else ''}, got {x!r}")


def _passthrough(name: str, x: Any) -> Any:
    return x


#: the options of the ``memory`` keyword (one per channel of ``layout.MEMORY_CHANNELS``): off value, check
_MEMORY_OPTIONS: dict[str, tuple[Any, Callable[[str, Any], Any]]] = {
    "integral_tau": (None, lambda n, x: _positive(n, x, allow_none=True)),
    "last_force": (False, _flag),
}
assert set(_MEMORY_OPTIONS) == {c.option for c in MEMORY_CHANNELS}, "one check per memory channel"


def _memory(name: str, x: Any) -> dict[str, Any] | None:
    """``None`` or a dict of memory options -> every option with its value (``None`` when none is on)."""
    if x is None:
        return None
    if not isinstance(x, dict):
        raise ValueError(f"{name} must be None or a dict with keys {sorted(_MEMORY_OPTIONS)}, got {x!r}")
    unknown = sorted(set(x) - set(_MEMORY_OPTIONS))
    if unknown:
        raise ValueError(f"{name}: unknown keys {unknown}; allowed {sorted(_MEMORY_OPTIONS)}")
    out = {k: check(f"{name}[{k!r}]", x.get(k, off)) for k, (off, check) in _MEMORY_OPTIONS.items()}
    return out if any(out[k] != off for k, (off, _) in _MEMORY_OPTIONS.items()) else None


# ---------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class Keyword:
    """Spec of one configuration keyword: its name, default, type, allowed values, help, the
    check that validates a given value (``check(name, value) -> value``) and how its command-line
    flag parses (``cli``: ``"value"``, ``"json"``, ``"bool"`` or ``None`` for no flag)."""

    name: str
    default: Any
    type: str
    help: str
    choices: tuple | None = None
    check: Callable[[str, Any], Any] = _passthrough
    cli: str | None = "value"
    parse: Callable[[str], Any] | None = None


def _float_or_none(s: str) -> float | None:
    return None if s.strip().lower() in ("none", "inf") else float(s)


def _kw(name: str, default: Any, type_: str, help_: str, check: Callable[[str, Any], Any] = _passthrough,
        choices: tuple | None = None, cli: str | None = "value",
        parse: Callable[[str], Any] | None = None) -> Any:
    """An :class:`EnvConfig` field whose metadata is the spec of keyword ``name``."""
    return field(metadata={"keyword": Keyword(name, default, type_, help_, choices, check, cli, parse)})


@dataclass(frozen=True)
class EnvConfig:
    """Validated configuration; ``to_dict()`` gives the JSON-able keywords back.

    Build it with :func:`make_config`; each field's ``metadata["keyword"]`` is the spec
    (:class:`Keyword`) of the keyword it is validated from (``grasp`` comes from ``contacts``).
    """

    task: str = _kw("task", "circle", "str", "reference trajectory", lambda n, x: TASK_REGISTRY.check(x, n),
                    choices=TASKS)
    preset: str = _kw("preset", "pressure", "str", "friction randomisation",
                      lambda n, x: PRESET_REGISTRY.check(x, n), choices=PRESETS)
    f_max: float | None = _kw("f_max", 30.0, "float > 0 or None",
                              "largest normal force in N ('none': unbounded, needs action_mode force)",
                              lambda n, x: _positive(n, x, allow_none=True), parse=_float_or_none)
    mu_f: float = _kw("mu_f", 0.8, "float > 0", "finger friction coefficient", _positive)
    control_dt: float = _kw("control_dt", 0.01, "float > 0", "control period (s)", _positive)
    physics_dt: float = _kw("physics_dt", 0.002, "float > 0",
                            "physics step (s), divides control_dt", _positive)
    max_cycles: int = _kw("max_cycles", 500, "int >= 1", "episode length (control steps)",
                          lambda n, x: _int(n, x, 1))
    body: Body = _kw("body", None, "dict, Body or None",
                     "the pushed body: {'vertices': [[x, y], ...], 'density': kg/m^2} (None: the "
                     "paper's triangle)", cli="json")
    grasp: Grasp = _kw("contacts", None, "list or None",
                       "finger contacts: [{'edge': i, 's': fraction}, ...] or points (None: the "
                       "paper's contacts)", cli="json")
    reward_weights: dict[str, float] = _kw(
        "reward_weights", None, "dict or None",
        f"reward weights, keys {sorted(DEFAULT_REWARD_WEIGHTS)} (None: {DEFAULT_REWARD_WEIGHTS})",
        cli="json")
    termination: dict[str, float] | None = _kw(
        "termination", "default", "dict, None or 'default'",
        f"early termination thresholds {{'pos': m, 'theta': rad}}; 'default': the task's "
        f"(Task.termination: {DEFAULT_TERMINATION}, none on task paper); None: never", cli="json")
    render_mode: str | None = _kw("render_mode", None, "str or None", "Gymnasium/PettingZoo render mode",
                                  lambda n, x: _choice(n, x, RENDER_MODES, allow_none=True),
                                  choices=RENDER_MODES, cli=None)
    action_mode: str = _kw("action_mode", "normalized", "str",
                           "normalized: actions in [-1, 1]; force: newtons",
                           lambda n, x: _choice(n, x, ACTION_MODES), choices=ACTION_MODES)
    quadrature: int = _kw("quadrature", 8, "int in [1, 64]", "friction cells per fan edge",
                          lambda n, x: _int("quadrature (cells per fan edge)", x, 1, 64))
    require_force_closure: bool = _kw("require_force_closure", True, "bool",
                                      "reject grasps that are not force-closure", _flag, cli="bool")
    render_pressure: bool = _kw("render_pressure", False, "bool",
                                "draw the pressure distribution as a heat map", _flag, cli="bool")
    memory: dict[str, Any] | None = _kw(
        "memory", None, "dict or None",
        "memory channels appended to every observation: {'integral_tau': s (leaky integral of the errors), "
        "'last_force': bool (own last force)} (None: none)", _memory, cli="json")
    raw: dict[str, Any] = field(repr=False, default_factory=dict)

    @property
    def n_substeps(self) -> int:
        return round(self.control_dt / self.physics_dt)

    @property
    def n_fingers(self) -> int:
        return self.grasp.n_fingers

    @property
    def force_scale(self) -> float:
        """Normaliser of forces in rewards and observations: ``f_max``, or 30 N if unbounded
        (``layout.UNBOUNDED_FORCE_SCALE``)."""
        return UNBOUNDED_FORCE_SCALE if self.f_max is None else self.f_max

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.raw.items()}
        d["body"] = self.body.to_config()
        d["contacts"] = self.grasp.to_config()
        d["reward_weights"] = dict(self.reward_weights)
        d["termination"] = None if self.termination is None else dict(self.termination)
        return d


#: keyword -> spec, in field order (the one table of keywords, defaults, types, allowed values, help)
FIELDS: dict[str, Keyword] = {f.metadata["keyword"].name: f.metadata["keyword"]
                              for f in dataclasses.fields(EnvConfig) if "keyword" in f.metadata}
#: keyword -> default
DEFAULTS: dict[str, Any] = {k: s.default for k, s in FIELDS.items()}


def _make_body(b: Any) -> Body:
    if b is None:
        body = paper_triangle()
    elif isinstance(b, Body):
        body = b
    elif isinstance(b, dict):
        extra = set(b) - {"vertices", "density"}
        if extra or "vertices" not in b:
            raise ValueError(f"body must be {{'vertices': [[x, y], ...], 'density': float}}, got {b!r}")
        body = make_body(b["vertices"], b.get("density", 200.0))
    else:
        body = make_body(b)
    if not body.mass > 0:
        raise ValueError(f"body mass must be positive, got {body.mass}")
    return body


def _termination(term: Any, task: str) -> dict[str, float] | None:
    if isinstance(term, str):
        if term != "default":
            raise ValueError(f"termination must be a dict, None or 'default', got {term!r}")
        term = TASK_REGISTRY[task].termination  # the task's default (trajectories.Task)
        if term == "default":
            return dict(DEFAULT_TERMINATION)
    if term is None:
        return None
    term = _weights("termination", term, {"pos": math.inf, "theta": math.inf})
    for k, v in term.items():
        if v <= 0:
            raise ValueError(f"termination[{k!r}] must be positive, got {v}")
    return term


def make_config(**kwargs: Any) -> EnvConfig:
    """Validate keywords (see :data:`FIELDS` / :data:`DEFAULTS`) into an :class:`EnvConfig`."""
    unknown = set(kwargs) - set(FIELDS)
    if unknown:
        raise ValueError(
            f"unknown configuration keys {sorted(unknown)}; allowed keys are {sorted(FIELDS)}"
        )
    c = {**DEFAULTS, **kwargs}
    v = {k: spec.check(k, c[k]) for k, spec in FIELDS.items()}  # per-keyword checks, in field order
    if v["f_max"] is None and v["action_mode"] == "normalized":
        raise ValueError("f_max=None (unbounded forces) needs action_mode='force': a normalised "
                         "action in [-1, 1] cannot map onto an unbounded force")
    ratio = v["control_dt"] / v["physics_dt"]
    if v["physics_dt"] > v["control_dt"] or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ValueError(f"control_dt ({v['control_dt']}) must be a whole multiple of physics_dt "
                         f"({v['physics_dt']})")
    body = _make_body(c["body"])
    grasp = make_grasp(body, c["contacts"], v["mu_f"], v["require_force_closure"])
    rw = _weights("reward_weights", c["reward_weights"] or {}, DEFAULT_REWARD_WEIGHTS)
    term = _termination(c["termination"], v["task"])
    tau = (v["memory"] or {}).get("integral_tau")
    if tau is not None and tau < v["control_dt"]:
        raise ValueError(f"memory['integral_tau'] must be at least control_dt ({v['control_dt']} s), got {tau}")
    raw = dict(c)
    raw.update({k: v[k] for k in ("f_max", "mu_f", "control_dt", "physics_dt", "max_cycles",
                                  "quadrature", "require_force_closure", "render_pressure", "memory")})
    return EnvConfig(task=v["task"], preset=v["preset"], f_max=v["f_max"], mu_f=v["mu_f"],
                     control_dt=v["control_dt"], physics_dt=v["physics_dt"],
                     max_cycles=v["max_cycles"], body=body, grasp=grasp, reward_weights=rw,
                     termination=term, render_mode=v["render_mode"], action_mode=v["action_mode"],
                     quadrature=v["quadrature"], require_force_closure=v["require_force_closure"],
                     render_pressure=v["render_pressure"], memory=v["memory"], raw=raw)


# ---------------------------------------------------------------------------- command line
#: shortcut flags that are not keywords (dest -> (flag, help))
_SHORTCUTS = {
    "force_weight": ("--force-weight", "reward weight of max_i F_in / f_max (sets reward_weights"
                                       f"['force']; default {DEFAULT_REWARD_WEIGHTS['force']})"),
    "no_termination": ("--no-termination", "never terminate early (termination=None)"),
    "config": ("--config", "further keywords as a JSON object or a path to a .json file "
                           "(body, contacts, reward_weights, termination, ...); flags override it"),
}
_ENV_DEST = "_env_flags"  # the namespace attribute that lists the env flags a parser has


def _json_value(s: str) -> Any:
    try:
        return json.loads(s)
    except json.JSONDecodeError as exc:
        if s.strip().lower() == "none":
            return None
        if s.strip() == "default":
            return "default"
        raise argparse.ArgumentTypeError(f"not JSON: {exc}") from exc


def _flag_name(key: str) -> str:
    return "--" + key.replace("_", "-")


def add_env_arguments(parser: argparse.ArgumentParser, only: Iterable[str] | None = None,
                      exclude: Iterable[str] = (), title: str = "environment configuration") -> None:
    """Add one flag per configuration keyword (from :data:`FIELDS`; help shows the default) plus
    ``--force-weight``, ``--no-termination`` and ``--config JSON|FILE``, to an argument group of
    ``parser``. Flags that are not given leave the namespace untouched (``argparse.SUPPRESS``),
    so :func:`env_config_from_args` changes only what was typed. ``only``/``exclude`` select
    keywords or shortcut names (e.g. ``only=("task", "preset", "force_weight")``)."""
    names = [k for k, s in FIELDS.items() if s.cli] + list(_SHORTCUTS)
    if only is not None:
        only = list(only)
        bad = set(only) - set(names)
        if bad:
            raise ValueError(f"add_env_arguments: unknown flags {sorted(bad)}; allowed {names}")
        names = [n for n in names if n in only]
    names = [n for n in names if n not in set(exclude)]
    g = parser.add_argument_group(title)
    S = argparse.SUPPRESS
    for n in names:
        if n in _SHORTCUTS:
            flag, help_ = _SHORTCUTS[n]
            if n == "force_weight":
                g.add_argument(flag, dest=n, type=float, default=S, metavar="W", help=help_)
            elif n == "no_termination":
                g.add_argument(flag, dest=n, action="store_true", default=S, help=help_)
            else:
                g.add_argument(flag, dest="env_config_json", default=S, metavar="JSON", help=help_)
            continue
        s = FIELDS[n]
        help_ = s.help if s.default is None and s.cli == "json" else f"{s.help} (default {s.default})"
        if s.cli == "bool":
            g.add_argument(_flag_name(n), dest=n, action=argparse.BooleanOptionalAction, default=S,
                           help=help_)
        elif s.cli == "json":
            g.add_argument(_flag_name(n), dest=n, type=_json_value, default=S, metavar="JSON",
                           help=help_)
        else:
            typ = s.parse or {"int": int, "float": float}.get(s.type.split()[0], str)
            g.add_argument(_flag_name(n), dest=n, type=typ, choices=s.choices, default=S,
                           metavar=None if s.choices else "N|none" if s.parse else typ.__name__.upper(),
                           help=help_)


def env_kwargs_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The :func:`make_config` keywords given on the command line (flags not given are left
    out; ``--config`` first, then the keyword flags, then ``--force-weight``/``--no-termination``)."""
    kw: dict[str, Any] = {}
    text = getattr(args, "env_config_json", None)
    if text:
        text = Path(text).read_text() if os.path.isfile(text) else text
        try:
            extra = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--config must be a JSON object or a .json file: {exc}") from exc
        if not isinstance(extra, dict):
            raise ValueError(f"--config must be a JSON object, got {type(extra).__name__}")
        kw.update(extra)
    for k, s in FIELDS.items():
        if s.cli and hasattr(args, k):
            kw[k] = getattr(args, k)
    if getattr(args, "force_weight", None) is not None:
        kw["reward_weights"] = {**(kw.get("reward_weights") or {}), "force": args.force_weight}
    if getattr(args, "no_termination", False):
        kw["termination"] = None
    return kw


def env_config_from_args(args: argparse.Namespace, base: dict[str, Any] | None = None,
                         **overrides: Any) -> EnvConfig:
    """:func:`make_config` of ``base`` (e.g. a run's stored ``env_config``), updated by the flags
    given on the command line, then by ``overrides``. ``--force-weight`` changes only the force
    weight of ``base``'s reward weights."""
    kw = dict(base or {})
    given = env_kwargs_from_args(args)
    if "reward_weights" in given and getattr(args, "force_weight", None) is not None \
            and not hasattr(args, "reward_weights") and isinstance(kw.get("reward_weights"), dict):
        given["reward_weights"] = {**kw["reward_weights"], **given["reward_weights"]}
    kw.update(given)
    kw.update(overrides)
    return make_config(**kw)


def keyword_table() -> str:
    """The keywords as a markdown table (keyword, default, type, meaning), from :data:`FIELDS`."""
    rows = ["| keyword | default | type | meaning |", "|---|---|---|---|"]
    for k, s in FIELDS.items():
        allowed = f" ({', '.join(map(str, s.choices))})" if s.choices else ""
        rows.append(f"| `{k}` | `{s.default!r}` | {s.type} | {s.help}{allowed} |")
    return "\n".join(rows)
