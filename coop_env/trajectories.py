"""Reference trajectories with analytic ``q_d``, ``q_d'``, ``q_d''`` (paper eq. 43 and more).

Every task is one parametric family, per axis (X, Y, theta)::

    q(t) = c0 + c1 t + sum_j A_j sin(w_j t + phi_j) + D s(min(t / T, 1))

with ``s`` the quintic minimum-jerk blend ``10 u^3 - 15 u^4 + 6 u^5``. Parameters are arrays
``(B, 3, P)`` so the batched simulator evaluates every environment at once.

A task is one :class:`Task` entry of ``TASK_REGISTRY`` (its parameter draw, its start, its
documentation); adding one is one function and one :func:`register_task` call
(``docs/adding-a-task.md``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from .jit import wrapper_address
from .registry import Names, Registry

N_SIN = 3
#: parameter layout along the last axis
C0, C1, D, T_BLEND = 0, 1, 2, 3
AMP, FREQ, PHASE = 4, 4 + N_SIN, 4 + 2 * N_SIN
N_PARAMS = 4 + 3 * N_SIN
N_DRAWS = 6 + 9 * N_SIN  # uniforms drawn per episode

__all__ = ["TASKS", "TASK_REGISTRY", "Task", "register_task", "N_PARAMS", "N_DRAWS", "sample_trajectory",
           "sample_trajectories", "sample_batch", "evaluate"]


@dataclass(frozen=True)
class Task:
    """One task: its parameter draw, its start and its one-line documentation.

    ``sample(u, p)`` (a numba ``@njit(cache=True)`` function) writes the task's columns of the
    reference parameters ``p`` (3, N_PARAMS) from uniforms ``u`` (N_DRAWS,) in [0, 1): ``u[6:]`` are
    the task's own; ``p`` arrives zeroed, with the random pose ``C0`` already set when
    ``random_pose``. The reference kernel is the parametric family of this module (:func:`evaluate`
    in numpy, compiled in ``task_kernels``), shared by every task. The start pose is ``start`` if
    given, else the reference's pose at t = 0 plus a small offset (``u[3:6]``: up to 2 cm, 0.05 rad).
    ``termination`` is what ``make_config(termination="default")`` (the default) gives on this task:
    ``"default"`` (``coop_env.config.DEFAULT_TERMINATION``), thresholds ``{"pos": m, "theta": rad}``
    (a key left out never terminates), or ``None`` (never; the ``paper`` task, whose start is 1.1 m
    off the reference).
    """

    name: str
    sample: Callable[[np.ndarray, np.ndarray], None]
    doc: str
    random_pose: bool = True
    start: tuple[float, float, float] | None = None
    termination: dict[str, float] | str | None = field(default="default", hash=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Task name must be a non-empty str, got {self.name!r}")
        if not callable(self.sample):
            raise TypeError(f"Task sample must be a callable sample(u, p), got {self.sample!r}")
        if self.start is not None and (len(self.start) != 3 or not np.all(np.isfinite(self.start))):
            raise ValueError(f"Task start must be None or a finite pose (X, Y, theta), got {self.start!r}")
        term = self.termination
        if term is None or term == "default":
            return
        if not isinstance(term, dict) or not term or set(term) - {"pos", "theta"} or not all(
                isinstance(v, numbers.Real) and not isinstance(v, bool) and v > 0 and not math.isnan(v)
                for v in term.values()):
            raise ValueError(f"Task termination must be 'default', None or positive thresholds "
                             f"{{'pos': m, 'theta': rad}}, got {term!r}")
        object.__setattr__(self, "termination", {k: float(v) for k, v in term.items()})


#: name -> :class:`Task` (reading it loads the installed plugins first: :mod:`coop_env.plugins`)
TASK_REGISTRY: Registry[Task] = Registry("task", Task)
#: task names (live view of ``TASK_REGISTRY``)
TASKS = Names(TASK_REGISTRY)


def register_task(task: Task, replace: bool = False) -> Task:
    """Add ``task`` to the registry (``make_config(task=task.name)`` then accepts it, in this process;
    in every process when called by an installed plugin, :mod:`coop_env.plugins`)."""
    return TASK_REGISTRY.register(task, replace)


def evaluate(params: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q_d, q_d', q_d'')`` each (B, 3) at times ``t`` (B,) for ``params`` (B, 3, N_PARAMS)."""
    t = np.asarray(t, float)[:, None]
    amp, w, ph = params[..., AMP:FREQ], params[..., FREQ:PHASE], params[..., PHASE:]
    arg = w * t[..., None] + ph
    sn, cs = np.sin(arg), np.cos(arg)
    q = params[..., C0] + params[..., C1] * t + (amp * sn).sum(-1)
    dq = params[..., C1] + (amp * w * cs).sum(-1)
    ddq = -(amp * w * w * sn).sum(-1)
    T = params[..., T_BLEND]
    has = T > 0
    u = np.clip(np.where(has, t / np.where(has, T, 1.0), 0.0), 0.0, 1.0)
    inside = has & (u < 1.0)
    Tsafe = np.where(has, T, 1.0)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = np.where(inside, (30 * u**2 - 60 * u**3 + 30 * u**4) / Tsafe, 0.0)
    dds = np.where(inside, (60 * u - 180 * u**2 + 120 * u**3) / Tsafe**2, 0.0)
    Dl = params[..., D]
    return q + Dl * np.where(has, s, 0.0), dq + Dl * ds, ddq + Dl * dds


@njit(cache=True, error_model="numpy")
def _paper(u, p):
    """X = sin t, Y = cos t, theta = 0.5 sin t (paper Section IV, eq. 43)."""
    p[0, AMP], p[0, FREQ], p[0, PHASE] = 1.0, 1.0, 0.0
    p[1, AMP], p[1, FREQ], p[1, PHASE] = 1.0, 1.0, np.pi / 2
    p[2, AMP], p[2, FREQ], p[2, PHASE] = 0.5, 1.0, 0.0


@njit(cache=True, error_model="numpy")
def _circle(u, p):
    r = 0.15 + 0.15 * u[6]
    w = 2 * np.pi / (8.0 + 8.0 * u[7]) * (1.0 if u[8] < 0.5 else -1.0)
    ph = 2 * np.pi * u[9]
    p[0, AMP], p[0, FREQ], p[0, PHASE] = r, w, ph + np.pi / 2
    p[1, AMP], p[1, FREQ], p[1, PHASE] = r, w, ph
    p[2, C1] = w * (-0.5 + u[10])


@njit(cache=True, error_model="numpy")
def _figure8(u, p):
    a, b = 0.15 + 0.15 * u[6], 0.08 + 0.07 * u[7]
    w = 2 * np.pi / (10.0 + 6.0 * u[8])
    p[0, AMP], p[0, FREQ] = a, w
    p[1, AMP], p[1, FREQ] = b, 2 * w
    p[2, AMP], p[2, FREQ] = 0.3, w


@njit(cache=True, error_model="numpy")
def _line(u, p):
    speed, ang = 0.03 + 0.07 * u[6], 2 * np.pi * u[7]
    p[0, C1], p[1, C1] = speed * np.cos(ang), speed * np.sin(ang)
    p[2, C1] = -0.1 + 0.2 * u[8]


@njit(cache=True, error_model="numpy")
def _random(u, p):
    i = 6
    for axis in range(3):
        scale = 0.3 if axis == 2 else 0.1
        for j in range(N_SIN):
            p[axis, AMP + j] = (0.3 + 0.7 * u[i]) * scale / (1 + j)
            p[axis, FREQ + j] = 0.2 + 1.0 * u[i + 1]
            p[axis, PHASE + j] = 2 * np.pi * u[i + 2]
            i += 3


@njit(cache=True, error_model="numpy")
def _hold(u, p):
    dist, ang = 0.1 + 0.2 * u[6], 2 * np.pi * u[7]
    p[0, D], p[1, D] = dist * np.cos(ang), dist * np.sin(ang)
    p[2, D] = -0.5 + u[8]
    T = 2.0 + 2.0 * u[9]
    p[0, T_BLEND], p[1, T_BLEND], p[2, T_BLEND] = T, T, T


register_task(Task("paper", _paper, "X = sin t, Y = cos t, theta = 0.5 sin t from (1, 0.5, 0.2) (paper Section IV)",
                   random_pose=False, start=(1.0, 0.5, 0.2), termination=None))
register_task(Task("circle", _circle, "circle of radius 0.15-0.3 m, period 8-16 s, random centre, phase and "
                                      "direction; theta turns with the tangent x a gain in [-0.5, 0.5]"))
register_task(Task("figure8", _figure8, "lemniscate-like X = a sin wt, Y = b sin 2wt; theta = 0.3 sin wt"))
register_task(Task("line", _line, "constant speed 0.03-0.1 m/s in a random direction, slow constant spin"))
register_task(Task("random", _random, "three random sinusoids per axis (smooth, bounded speed)"))
register_task(Task("hold", _hold, "a minimum-jerk move to a random pose 0.1-0.3 m away within 2-4 s, then hold"))


@njit(cache=True, error_model="numpy")
def _begin(ids, u, params, random_pose):
    """Zero the parameters of envs ``ids`` and draw the random pose ``C0`` from ``u[:, 0:3]``."""
    for j in range(ids.shape[0]):
        p = params[ids[j]]
        p[:] = 0.0
        if random_pose:
            p[0, C0] = -0.2 + 0.4 * u[j, 0]
            p[1, C0] = -0.2 + 0.4 * u[j, 1]
            p[2, C0] = -np.pi + 2 * np.pi * u[j, 2]


@njit(cache=True, error_model="numpy")
def _start(ids, u, params, q0, fixed, start):
    """Start poses ``q0[ids]``: ``start`` if ``fixed``, else the reference at t = 0 plus the offset
    ``u[:, 3:6]`` (the blend is 0 at t = 0)."""
    for j in range(ids.shape[0]):
        i = ids[j]
        if fixed:
            q0[i, 0], q0[i, 1], q0[i, 2] = start[0], start[1], start[2]
            continue
        p = params[i]
        for ax in range(3):
            q = p[ax, C0]
            for k in range(N_SIN):
                q += p[ax, AMP + k] * np.sin(p[ax, PHASE + k])
            q0[i, ax] = q
        q0[i, 0] += -0.02 + 0.04 * u[j, 3]
        q0[i, 1] += -0.02 + 0.04 * u[j, 4]
        q0[i, 2] += -0.05 + 0.1 * u[j, 5]


#: the signature a task's ``sample(u, p)`` is compiled for: ``u`` (N_DRAWS,), ``p`` (3, N_PARAMS), C order
SAMPLE_SIG = types.void(types.float64[::1], types.float64[:, ::1])
_SAMPLE_FN = types.FunctionType(SAMPLE_SIG)
_SAMPLE_ADDRESSES: dict[Callable, int | None] = {}


@intrinsic
def _sampler(typingctx, addr):
    """A task's compiled ``sample`` as a function value, from the address of its C wrapper."""

    def codegen(context, builder, sig, args):
        fn = cgutils.create_struct_proxy(_SAMPLE_FN)(context, builder)
        vp = context.get_value_type(types.voidptr)
        fn.c_addr = builder.inttoptr(args[0], vp)
        fn.py_addr = cgutils.get_null_value(vp)
        fn.jit_addr = cgutils.get_null_value(vp)
        return fn._getvalue()

    return _SAMPLE_FN(types.intp), codegen


@njit(cache=True, error_model="numpy")
def _sample_rows(addr, ids, u, params):
    """``sample(u[j], params[ids[j]])`` for every row, ``sample`` given by its wrapper's address."""
    sample = _sampler(addr)
    for j in range(ids.shape[0]):
        sample(u[j], params[ids[j]])


def sample_batch(task: Task, ids: np.ndarray, u: np.ndarray, params: np.ndarray, q0: np.ndarray) -> None:
    """Episode parameters ``params[ids]`` (3, N_PARAMS) and start poses ``q0[ids]`` of ``task`` from
    the rows of ``u`` (len(ids), N_DRAWS) (``ids`` int64, distinct). The task's draw runs in one
    compiled loop over the rows (through its compiled entry's address, ``SAMPLE_SIG``)."""
    _begin(ids, u, params, task.random_pose)
    if ids.shape[0]:
        if task.sample not in _SAMPLE_ADDRESSES:
            _SAMPLE_ADDRESSES[task.sample] = wrapper_address(task.sample, SAMPLE_SIG)
        addr = _SAMPLE_ADDRESSES[task.sample]
        if addr is None:  # not compiled (NUMBA_DISABLE_JIT): one Python call per row
            for uj, i in zip(u, ids.tolist()):
                task.sample(uj, params[i])
        else:
            _sample_rows(addr, ids, u, params)
    fixed = task.start is not None
    _start(ids, u, params, q0, fixed, np.asarray(task.start if fixed else (0.0, 0.0, 0.0), dtype=float))


def sample_trajectory(task: str, u: np.ndarray, p: np.ndarray, q0: np.ndarray) -> None:
    """One episode's parameters ``p`` (3, N_PARAMS) and start pose ``q0`` (3,) of ``task`` (a name),
    written in full, from uniforms ``u`` (N_DRAWS,) in [0, 1)."""
    pp, qq = sample_trajectories(task, np.asarray(u, dtype=float)[None])
    p[:] = pp[0]
    q0[:] = qq[0]


def sample_trajectories(task: str, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Episode parameters (n, 3, N_PARAMS) and start poses (n, 3) of ``task`` for the rows of
    ``u`` (n, N_DRAWS)."""
    TASK_REGISTRY.check(task)
    u = np.ascontiguousarray(u, dtype=float)
    p, q0 = np.empty((u.shape[0], 3, N_PARAMS)), np.empty((u.shape[0], 3))
    sample_batch(TASK_REGISTRY[task], np.arange(u.shape[0]), u, p, q0)
    return p, q0
