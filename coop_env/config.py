"""Configuration keywords shared by ``parallel_env``, ``env``, ``gymnasium.make`` and the batched
core, with validation (unknown keys and bad values raise ``ValueError`` naming the argument)."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any

from .geometry import Body, Grasp, make_body, make_grasp, paper_triangle
from .presets import PRESETS
from .trajectories import TASKS

DEFAULT_REWARD_WEIGHTS = {"pos": 1.0, "theta": 0.5, "force": 0.2, "termination": 20.0}
DEFAULT_TERMINATION = {"pos": 0.5, "theta": 1.5}
RENDER_MODES = ("human", "rgb_array")
ACTION_MODES = ("normalized", "force")

#: keyword -> default
DEFAULTS: dict[str, Any] = {
    "task": "circle",
    "preset": "pressure",
    "f_max": 30.0,
    "mu_f": 0.8,
    "control_dt": 0.01,
    "physics_dt": 0.002,
    "max_cycles": 500,
    "body": None,
    "contacts": None,
    "reward_weights": None,
    "termination": "default",
    "render_mode": None,
    "action_mode": "normalized",
    "quadrature": 8,
    "require_force_closure": True,
    "render_pressure": False,
}


@dataclass(frozen=True)
class EnvConfig:
    """Validated configuration; ``to_dict()`` gives the JSON-able keywords back."""

    task: str
    preset: str
    f_max: float | None
    mu_f: float
    control_dt: float
    physics_dt: float
    max_cycles: int
    body: Body
    grasp: Grasp
    reward_weights: dict[str, float]
    termination: dict[str, float] | None
    render_mode: str | None
    action_mode: str
    quadrature: int
    require_force_closure: bool
    render_pressure: bool
    raw: dict[str, Any] = field(repr=False, default_factory=dict)

    @property
    def n_substeps(self) -> int:
        return round(self.control_dt / self.physics_dt)

    @property
    def n_fingers(self) -> int:
        return self.grasp.n_fingers

    @property
    def force_scale(self) -> float:
        """Normaliser of forces in rewards and observations: ``f_max``, or 30 N if unbounded."""
        return 30.0 if self.f_max is None else self.f_max

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.raw.items()}
        d["body"] = self.body.to_config()
        d["contacts"] = self.grasp.to_config()
        d["reward_weights"] = dict(self.reward_weights)
        d["termination"] = None if self.termination is None else dict(self.termination)
        return d


def _positive(name: str, x: Any, allow_none: bool = False) -> float | None:
    if x is None and allow_none:
        return None
    if _is_bool(x) or not isinstance(x, numbers.Real) or not math.isfinite(x) or x <= 0:
        extra = " or None" if allow_none else ""
        raise ValueError(f"{name} must be a positive finite number{extra}, got {x!r}")
    return float(x)


def _is_bool(x: Any) -> bool:
    return isinstance(x, bool) or type(x).__name__ == "bool_"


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


def make_config(**kwargs: Any) -> EnvConfig:
    """Validate keywords (see ``DEFAULTS``) into an :class:`EnvConfig`."""
    unknown = set(kwargs) - set(DEFAULTS)
    if unknown:
        raise ValueError(
            f"unknown configuration keys {sorted(unknown)}; allowed keys are {sorted(DEFAULTS)}"
        )
    c = {**DEFAULTS, **kwargs}
    if c["task"] not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {c['task']!r}")
    if c["preset"] not in PRESETS:
        raise ValueError(f"preset must be one of {PRESETS}, got {c['preset']!r}")
    if c["action_mode"] not in ACTION_MODES:
        raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {c['action_mode']!r}")
    f_max = _positive("f_max", c["f_max"], allow_none=True)
    if f_max is None and c["action_mode"] == "normalized":
        raise ValueError("f_max=None (unbounded forces) needs action_mode='force': a normalised "
                         "action in [-1, 1] cannot map onto an unbounded force")
    mu_f = _positive("mu_f", c["mu_f"])
    control_dt = _positive("control_dt", c["control_dt"])
    physics_dt = _positive("physics_dt", c["physics_dt"])
    ratio = control_dt / physics_dt
    if physics_dt > control_dt or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ValueError(f"control_dt ({control_dt}) must be a whole multiple of physics_dt "
                         f"({physics_dt})")
    mc = _int("max_cycles", c["max_cycles"], 1)
    q = _int("quadrature (cells per fan edge)", c["quadrature"], 1, 64)
    rfc = _flag("require_force_closure", c["require_force_closure"])
    rp = _flag("render_pressure", c["render_pressure"])
    b = c["body"]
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
    grasp = make_grasp(body, c["contacts"], mu_f, rfc)
    rw = _weights("reward_weights", c["reward_weights"] or {}, DEFAULT_REWARD_WEIGHTS)
    term = c["termination"]
    if isinstance(term, str):
        if term != "default":
            raise ValueError(f"termination must be a dict, None or 'default', got {term!r}")
        term = None if c["task"] == "paper" else dict(DEFAULT_TERMINATION)
    elif term is not None:
        term = _weights("termination", term, {"pos": math.inf, "theta": math.inf})
        for k, v in term.items():
            if v <= 0:
                raise ValueError(f"termination[{k!r}] must be positive, got {v}")
    rm = c["render_mode"]
    if rm is not None and rm not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {rm!r}")
    raw = dict(c)
    raw.update(f_max=f_max, mu_f=mu_f, control_dt=control_dt, physics_dt=physics_dt,
               max_cycles=mc, quadrature=q, require_force_closure=rfc, render_pressure=rp)
    return EnvConfig(c["task"], c["preset"], f_max, mu_f, control_dt, physics_dt, mc, body, grasp,
                     rw, term, rm, c["action_mode"], q, rfc, rp, raw)
