"""Where things are in the arrays the environments exchange: the one home of the layouts.

- the per-agent observation (``obs_dim(N) = 18 + N`` entries) and the global state
  (``state_dim(N) = 16 + 2N``) as named slices (:func:`obs_layout`, :func:`state_layout`) with
  the scales that bring each observation entry to order 1;
- the action mapping of Section II (eq. 4 constraints) forward, normalised command -> finger
  force ``F_n = F_max (a0 + 1) / 2``, ``F_t = a1 mu_f F_n`` (:func:`action_to_force`, compiled;
  :func:`actions_to_forces`, arrays), and its inverse (:func:`forces_to_actions`);
- the friction-cone edges ``W_i (1, +-mu_f)`` of the linearised cones (:func:`cone_edges`,
  :func:`cone_edge_pair`, :func:`edge_weights_to_force`);
- the optional memory channels appended to the observation (:data:`MEMORY_CHANNELS`, off by
  default: ``obs_layout(N, memory=...)``, :func:`memory_channels`);
- the agent names ``finger_0 ... finger_{N-1}`` (:func:`agent_names`) and the info keys;
- the scales of the reward's tracking terms (:data:`REWARD_POS_SCALE`, :data:`REWARD_THETA_SCALE`) and
  the force normaliser of unbounded forces (:data:`UNBOUNDED_FORCE_SCALE`);
- the slots of Newton's warm start kept per environment (:data:`WARM_START`, ``Solver.cache``).

The compiled helpers (``@njit``, ``inline="always"``) are the ones the step kernels call, so the
numpy and the compiled paths share one formula.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from numba import njit

__all__ = [
    "POS_SCALE", "THETA_SCALE", "VEL_SCALE", "OMEGA_SCALE", "ACC_SCALE",
    "Field", "Layout", "OBS_FIELDS", "STATE_FIELDS", "OBS_BASE", "STATE_BASE", "OBS_SHARED",
    "ERR_ENTRIES", "MemoryChannel", "MEMORY_CHANNELS", "memory_channels", "memory_table",
    "obs_layout", "state_layout", "obs_dim", "state_dim", "observation_table", "state_table",
    "AGENT_PREFIX", "agent_names", "agent_index", "INFO_KEYS", "AGENT_INFO_KEYS",
    "ACTION_DIM", "action_to_force", "clip_to_cone", "actions_to_forces", "forces_to_actions",
    "reachable_mu",
    "cone_edge_pair", "edge_weights_to_force", "cone_edges",
    "REWARD_POS_SCALE", "REWARD_THETA_SCALE", "UNBOUNDED_FORCE_SCALE",
    "WARM_START_FIELDS", "WARM_START", "WARM_START_DIM", "WARM_VALID", "WARM_TWIST", "WARM_PASS", "N_PASS_TERMS",
]

# ---------------------------------------------------------------------- observation scales
POS_SCALE = 0.1  # m
THETA_SCALE = 0.5  # rad
VEL_SCALE = 0.5  # m/s
OMEGA_SCALE = 1.0  # rad/s
ACC_SCALE = 1.0  # m/s^2 and rad/s^2

# ---------------------------------------------------------------------- reward scales (eq. 2's objective)
#: the tracking terms ``w_pos exp(-|e_p| / REWARD_POS_SCALE) + w_theta exp(-|e_theta| / REWARD_THETA_SCALE)``
REWARD_POS_SCALE = 0.05  # m
REWARD_THETA_SCALE = 0.2  # rad
#: ``F_scale`` of the force term and of ``last_force`` when forces are unbounded (``f_max=None``)
UNBOUNDED_FORCE_SCALE = 30.0  # N


@dataclass(frozen=True)
class Field:
    """One named entry of a flat layout: ``size + per_finger * N`` numbers.

    ``content`` and ``unit`` document it; ``scale`` is the divisor that brings an observation
    entry to order 1 (``None``: not scaled)."""

    name: str
    size: int
    content: str
    scale: float | None = None
    unit: str = ""
    per_finger: int = 0

    def length(self, n_fingers: int) -> int:
        return self.size + self.per_finger * n_fingers


#: the per-agent observation (object frame, scaled to order 1; ``CoopPushCore.observations``)
OBS_FIELDS: tuple[Field, ...] = (
    Field("pos_err", 2, "position error `q - q_d` (x, y), object frame", POS_SCALE, "m"),
    Field("theta_err", 1, "orientation error, wrapped", THETA_SCALE, "rad"),
    Field("vel_err", 2, "velocity error, object frame", VEL_SCALE, "m/s"),
    Field("omega_err", 1, "angular-velocity error", OMEGA_SCALE, "rad/s"),
    Field("ref_vel", 2, "reference velocity, object frame", VEL_SCALE, "m/s"),
    Field("ref_omega", 1, "reference angular velocity", OMEGA_SCALE, "rad/s"),
    Field("ref_acc", 2, "reference acceleration, object frame", ACC_SCALE, "m/s^2"),
    Field("ref_alpha", 1, "reference angular acceleration", ACC_SCALE, "rad/s^2"),
    Field("heading", 2, "`cos theta`, `sin theta`"),
    Field("contact", 2, "own contact point `L_i` (body frame)", POS_SCALE, "m"),
    Field("normal", 2, "own inward normal `n_i` (body frame)"),
    Field("agent_id", 0, "one-hot agent index", per_finger=1),
)

#: the global state (world frame, nothing of the hidden friction; ``CoopPushCore.state``)
STATE_FIELDS: tuple[Field, ...] = (
    Field("pose", 3, "X, Y, theta", unit="m, m, rad"),
    Field("vel", 3, "Xdot, Ydot, thetadot", unit="m/s, m/s, rad/s"),
    Field("ref_pose", 3, "reference pose", unit="m, m, rad"),
    Field("ref_vel", 3, "reference velocity", unit="m/s, m/s, rad/s"),
    Field("ref_acc", 3, "reference acceleration", unit="m/s^2, m/s^2, rad/s^2"),
    Field("time", 1, "time", unit="s"),
    Field("finger_forces", 0, "finger i's last applied `F_in, F_it` (after clipping)",
          unit="N", per_finger=2),
)


class Layout:
    """Named slices of a flat vector: ``layout.pos_err`` or ``layout["pos_err"]`` is a ``slice``;
    ``layout.dim`` its length; iteration gives ``(name, slice)`` pairs in order."""

    def __init__(self, fields: tuple[Field, ...], n_fingers: int):
        if isinstance(n_fingers, bool) or not isinstance(n_fingers, (int, np.integer)) or n_fingers < 1:
            raise ValueError(f"n_fingers must be a positive int, got {n_fingers!r}")
        self.fields = fields
        self.n_fingers = int(n_fingers)
        self._slices: dict[str, slice] = {}
        i = 0
        for f in fields:
            k = f.length(self.n_fingers)
            self._slices[f.name] = slice(i, i + k)
            i += k
        self.dim = i

    def __getitem__(self, name: str) -> slice:
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(f"no entry {name!r}; entries are {list(self._slices)}") from None

    def __getattr__(self, name: str) -> slice:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._slices[name]
        except KeyError:
            raise AttributeError(f"no entry {name!r}; entries are {list(self._slices)}") from None

    def __iter__(self):
        return iter(self._slices.items())

    def __len__(self) -> int:
        return self.dim

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._slices)

    def span(self, first: str, last: str) -> slice:
        """The slice from entry ``first`` to entry ``last`` (both included)."""
        return slice(self[first].start, self[last].stop)

    def __repr__(self) -> str:
        body = ", ".join(f"{k}=[{s.start}:{s.stop}]" for k, s in self._slices.items())
        return f"Layout(n_fingers={self.n_fingers}, dim={self.dim}: {body})"


# ---------------------------------------------------------------------- memory channels
@dataclass(frozen=True)
class MemoryChannel:
    """An optional observation entry that carries history (what lets a policy identify the hidden
    friction), appended after ``agent_id`` when its ``option`` of the ``memory`` configuration
    keyword is set (``coop_env.config``). ``field`` is its observation entry; ``in_state``: the
    global state carries it too (appended after ``finger_forces``), so a centralized critic reading
    the state sees what the actors remember; ``option_help`` documents the option's value.

    A new channel is one entry here, its option's check in ``coop_env.config``, and its update in
    ``task_kernels._memory_env`` (the compiled per-step kernel)."""

    field: Field
    option: str
    option_help: str
    in_state: bool = False


#: the memory channels, in the order they follow ``agent_id`` (each off by default)
MEMORY_CHANNELS: tuple[MemoryChannel, ...] = (
    MemoryChannel(Field("err_integral", 3, "leaky integral of the observation's `pos_err`, `theta_err`: "
                        "`z <- z + dt (e - z / tau)`, 0 at reset; the entry is `z / tau`", unit="1"),
                  "integral_tau", "seconds > 0, at least control_dt: the integral's time constant tau",
                  in_state=True),
    MemoryChannel(Field("last_force", 2, "own last applied `F_in, F_it` (after clipping) / `F_scale`", unit="1"),
                  "last_force", "bool: add the channel"),
)
_CHANNELS = {c.field.name: c for c in MEMORY_CHANNELS}


def memory_channels(memory: Any = None) -> tuple[str, ...]:
    """The names of the memory channels that are on, in layout order: ``memory`` is ``None`` (none),
    the ``memory`` configuration value (a dict of :data:`MEMORY_CHANNELS` options, e.g.
    ``{"integral_tau": 0.5, "last_force": True}``; an option that is ``None`` or ``False`` is off),
    an ``EnvConfig`` (its ``memory``) or a sequence of channel names."""
    if memory is None:
        return ()
    if hasattr(memory, "memory") and not isinstance(memory, dict):  # an EnvConfig
        return memory_channels(memory.memory)
    if isinstance(memory, dict):
        options = {c.option for c in MEMORY_CHANNELS}
        unknown = sorted(set(memory) - options)
        if unknown:
            raise ValueError(f"memory: unknown options {unknown}; allowed {sorted(options)}")
        return tuple(c.field.name for c in MEMORY_CHANNELS if memory.get(c.option) not in (None, False))
    if isinstance(memory, str):
        memory = (memory,)
    names = tuple(memory)
    unknown = [n for n in names if n not in _CHANNELS]
    if unknown:
        raise ValueError(f"memory: unknown channels {unknown}; channels are {list(_CHANNELS)}")
    return tuple(n for n in _CHANNELS if n in names)


@cache
def _layout(kind: str, n_fingers: int, channels: tuple[str, ...]) -> Layout:
    fields = OBS_FIELDS if kind == "obs" else STATE_FIELDS
    extra = tuple(_CHANNELS[n].field for n in channels if kind == "obs" or _CHANNELS[n].in_state)
    return Layout(fields + extra, n_fingers)


def obs_layout(n_fingers: int, memory: Any = None) -> Layout:
    """The per-agent observation of ``n_fingers`` fingers as named slices (:data:`OBS_FIELDS`, then
    the memory channels that ``memory`` turns on, see :func:`memory_channels`)."""
    return _layout("obs", n_fingers, memory_channels(memory))


def state_layout(n_fingers: int, memory: Any = None) -> Layout:
    """The global state of ``n_fingers`` fingers as named slices (:data:`STATE_FIELDS`, then the
    memory channels of ``memory`` that the state carries)."""
    return _layout("state", n_fingers, memory_channels(memory))


def obs_dim(n_fingers: int, memory: Any = None) -> int:
    """Length of one agent's observation."""
    return obs_layout(n_fingers, memory).dim


def state_dim(n_fingers: int, memory: Any = None) -> int:
    """Length of the global state."""
    return state_layout(n_fingers, memory).dim


#: observation entries that do not depend on N (the one-hot index follows them)
OBS_BASE = sum(f.size for f in OBS_FIELDS)
#: state entries before the finger forces
STATE_BASE = sum(f.size for f in STATE_FIELDS)
#: the leading observation entries that are the same for every agent (pose error ... heading)
OBS_SHARED = obs_layout(1).heading.stop
#: the observation entries the ``err_integral`` memory channel integrates (``pos_err``, ``theta_err``)
ERR_ENTRIES = obs_layout(1).span("pos_err", "theta_err")


def _index_text(f: Field, start: int) -> str:
    """Index range of a field; symbolic in N for the per-finger one (the last)."""
    if f.per_finger:
        return f"{start} ... {start - 1}+N"
    stop = start + f.size - 1
    return str(start) if stop == start else f"{start}-{stop}"


def _scale_text(f: Field) -> str:
    return "1" if f.scale is None else f"/ {f.scale:g} {f.unit}"


def observation_table() -> str:
    """The observation layout as a markdown table (index, name, content, scale), N symbolic."""
    rows = ["| index | name | content | scale |", "| --- | --- | --- | --- |"]
    i = 0
    for f in OBS_FIELDS:
        rows.append(f"| {_index_text(f, i)} | `{f.name}` | {f.content} | {_scale_text(f)} |")
        i += f.size
    return "\n".join(rows)


def state_table() -> str:
    """The state layout as a markdown table (index, name, content, unit), N symbolic."""
    rows = ["| index | name | content | unit |", "| --- | --- | --- | --- |"]
    i = 0
    for f in STATE_FIELDS:
        idx = (f"{i}+2i, {i + 1}+2i" if f.per_finger else
               (str(i) if f.size == 1 else f"{i}-{i + f.size - 1}"))
        rows.append(f"| {idx} | `{f.name}` | {f.content} | {f.unit} |")
        i += f.size
    return "\n".join(rows)


#: Newton's warm start per environment (``Solver.cache``, (B, WARM_START_DIM); ``physics._integrate_env``),
#: kept across control steps and zeroed at reset
WARM_START_FIELDS: tuple[Field, ...] = (
    Field("valid", 1, "1 once the other slots hold a twist"),
    Field("twist", 3, "the last evaluated midpoint twist (body frame)", unit="m/s, m/s, rad/s"),
    Field("cell_pass", 10, "its cell pass: the dissipation terms of `physics._dissipation_terms`"),
)
#: the warm-start slots as named slices (``WARM_START.twist``)
WARM_START = Layout(WARM_START_FIELDS, 1)
WARM_START_DIM = WARM_START.dim
#: first slots of the flag, the twist and the cell-pass terms, and the number of those terms (for the kernels)
WARM_VALID, WARM_TWIST, WARM_PASS = WARM_START.valid.start, WARM_START.twist.start, WARM_START.cell_pass.start
N_PASS_TERMS = WARM_START.cell_pass.stop - WARM_PASS


def memory_table() -> str:
    """The memory channels as a markdown table (name, entries, content, option, in the state)."""
    rows = ["| name | entries | content | `memory` option | in `state()` |", "| --- | --- | --- | --- | --- |"]
    for c in MEMORY_CHANNELS:
        rows.append(f"| `{c.field.name}` | {c.field.size} | {c.field.content} | `{c.option}`: {c.option_help} | "
                    f"{'yes' if c.in_state else 'no'} |")
    return "\n".join(rows)


# ---------------------------------------------------------------------- agents and infos
AGENT_PREFIX = "finger_"

#: keys of a step's info, shared by every view (arrays ``(B, ...)`` in the core and the vector
#: env, one env's values in the Gymnasium and PettingZoo views)
INFO_KEYS = ("pos_err", "theta_err", "max_normal", "normal_forces", "tangential_forces",
             "friction_power", "time")
#: the extra keys of ``infos[agent]`` in the PettingZoo views: that agent's own forces
AGENT_INFO_KEYS = ("normal_force", "tangential_force")


def agent_names(n_fingers: int) -> list[str]:
    """``["finger_0", ..., "finger_{N-1}"]``: agent ``i`` controls finger ``i``."""
    return [f"{AGENT_PREFIX}{i}" for i in range(n_fingers)]


def agent_index(name: str, n_fingers: int) -> int:
    """The finger index of agent ``name``; ``ValueError`` for a name that is not an agent."""
    names = agent_names(n_fingers)
    if name not in names:
        raise ValueError(f"unknown agent {name!r}; agents are {names}")
    return names.index(name)


# ---------------------------------------------------------------------- action mapping
#: numbers per finger in an action (normal, tangential) and in a force (F_n, F_t)
ACTION_DIM = 2


@njit(cache=True, error_model="numpy", inline="always")
def action_to_force(a0: float, a1: float, normalized: bool, f_max: float, mu_f: float) -> tuple[float, float]:
    """One finger's command -> nominal force ``(F_n, F_t)`` in newtons (Section II constraints).

    Normalised: ``a0, a1`` clipped to [-1, 1], ``F_n = f_max (a0 + 1) / 2``,
    ``F_t = a1 mu_f F_n`` (nominal ``mu_f``). Force mode: ``F_n = clip(a0, 0, f_max)``,
    ``F_t = a1``. ``f_max`` is ``inf`` when unbounded. The simulator then clips ``F_t`` to the
    true cone (:func:`clip_to_cone`)."""
    if normalized:
        a0 = min(1.0, max(-1.0, a0))
        a1 = min(1.0, max(-1.0, a1))
        fn = f_max * 0.5 * (a0 + 1.0)
        ft = a1 * mu_f * fn
    else:
        fn = min(f_max, max(0.0, a0))
        ft = a1
    return fn, ft


@njit(cache=True, error_model="numpy", inline="always")
def clip_to_cone(fn: float, ft: float, mu: float) -> float:
    """``F_t`` clipped to the friction cone ``|F_t| <= mu F_n`` (the finger slips beyond it)."""
    lim = mu * fn
    return min(lim, max(-lim, ft))


@njit(cache=True, error_model="numpy")
def _actions_to_forces(a, normalized, f_max, mu_f, mu_true, clip, out):
    for k in range(a.shape[0]):
        fn, ft = action_to_force(a[k, 0], a[k, 1], normalized, f_max, mu_f)
        if clip:
            ft = clip_to_cone(fn, ft, mu_true[k])
        out[k, 0] = fn
        out[k, 1] = ft


def actions_to_forces(actions: Any, cfg: Any, mu_true: Any = None) -> np.ndarray:
    """Actions (..., 2) in ``cfg``'s action space -> finger forces (..., 2) ``(F_n, F_t)`` by
    :func:`action_to_force` (the compiled formula the simulator uses); ``cfg`` is an
    ``EnvConfig`` (reads ``action_mode``, ``f_max``, ``mu_f``). ``mu_true`` (broadcastable to
    ``actions.shape[:-1]``) also clips ``F_t`` to the true cone, as the simulator does."""
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != ACTION_DIM:
        raise ValueError(f"actions must have shape (..., {ACTION_DIM}), got {a.shape}")
    flat = np.ascontiguousarray(a.reshape(-1, ACTION_DIM))
    clip = mu_true is not None
    mt = (np.ascontiguousarray(np.broadcast_to(np.asarray(mu_true, np.float64), a.shape[:-1]).reshape(-1))
          if clip else np.zeros(1))
    out = np.empty_like(flat)
    f_max = np.inf if cfg.f_max is None else float(cfg.f_max)
    _actions_to_forces(flat, cfg.action_mode == "normalized", f_max, float(cfg.mu_f), mt, clip, out)
    return out.reshape(a.shape)


def forces_to_actions(forces: Any, cfg: Any) -> np.ndarray:
    """Finger forces (..., 2) -> actions (..., 2) in ``cfg``'s action space: the inverse of
    :func:`actions_to_forces`.

    Normalised: ``a0 = 2 F_n / f_max - 1``, ``a1 = F_t / (mu_f F_n)`` (0 where ``F_n = 0``), both
    clipped to [-1, 1]; force mode: the forces themselves (a copy)."""
    f = np.asarray(forces, dtype=np.float64)
    if cfg.action_mode != "normalized":
        return f.copy()
    fn, ft = f[..., 0], f[..., 1]
    a0 = np.clip(2.0 * fn / cfg.f_max - 1.0, -1.0, 1.0)
    den = cfg.mu_f * fn
    a1 = np.where(den > 1e-12, ft / np.where(den > 1e-12, den, 1.0), 0.0)
    return np.stack([a0, np.clip(a1, -1.0, 1.0)], axis=-1)


def reachable_mu(cfg: Any, mu_true: Any) -> np.ndarray:
    """Friction coefficient of the cone of forces the action space can apply with true finger
    friction ``mu_true``: ``min(mu_true, mu_f)`` in the normalised mode (``|F_t| <= mu_f F_n`` by
    construction, then clipped to the true cone), ``mu_true`` in force mode."""
    mu = np.asarray(mu_true, dtype=np.float64)
    return np.minimum(mu, float(cfg.mu_f)) if cfg.action_mode == "normalized" else mu.copy()


# ---------------------------------------------------------------------- friction-cone edges
@njit(cache=True, error_model="numpy", inline="always")
def cone_edge_pair(gn: float, gt: float, mu: float) -> tuple[float, float]:
    """The two edges ``g_n + mu g_t`` and ``g_n - mu g_t`` of a linearised cone, from the
    normal and tangential parts ``g_n, g_t`` of one finger's column pair (a wrench row, or a
    direction coordinate)."""
    return gn + mu * gt, gn - mu * gt


@njit(cache=True, error_model="numpy", inline="always")
def edge_weights_to_force(lam_plus: float, lam_minus: float, mu: float) -> tuple[float, float]:
    """Force of the edge combination ``lam+ (1, mu) + lam- (1, -mu)``: ``(F_n, F_t)``."""
    return lam_plus + lam_minus, mu * (lam_plus - lam_minus)


def cone_edges(W: Any, mu_f: Any) -> np.ndarray:
    """Edges of the linearised friction cones: ``W`` (..., R, 2N) with finger ``i``'s normal and
    tangential columns at ``2i, 2i+1`` -> (..., R, 2N) with columns ``W_in + mu_f W_it`` and
    ``W_in - mu_f W_it`` (the primitive wrenches ``W_i (1, +-mu_f)``). ``mu_f``: a scalar or one
    per leading index (broadcast against ``W.shape[:-2]``)."""
    W = np.asarray(W, dtype=float)
    if W.ndim < 2 or W.shape[-1] % 2:
        raise ValueError(f"W must have shape (..., R, 2N), got {W.shape}")
    mu = np.asarray(mu_f, dtype=float)[..., None, None]
    gn, gt = W[..., 0::2], W[..., 1::2]
    E = np.empty(np.broadcast_shapes(W.shape, mu.shape))
    E[..., 0::2] = gn + mu * gt
    E[..., 1::2] = gn - mu * gt
    return E
