"""Per-phase cycle counters inside the compiled step and reset kernels, compiled out by default.

The kernels read ``solver.timers``: ``None`` (the default) compiles every counter away (the
helpers below are numba overloads that are no-ops for ``None``, so the default kernels are the
same machine code as without them); an int64 array ``(B, len(PHASES))`` instead adds the time
stamp counter's ticks spent in each phase of env ``b`` to row ``b`` (a separately compiled and
cached specialisation). ``attach(core)`` switches a core to the counting kernels;
``docs/fixed_cost.py`` turns the counts into the per-phase breakdown of ``docs/performance.md``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload

__all__ = ["PHASES", "attach", "detach", "ticks_per_second"]

#: the counted phases, in column order: per control step the finger wrench, the physics (all of
#: ``_integrate_env``), its passes over the friction cells (part of the physics), the reference
#: and the rest of the post-step (errors, reward, observations); per reset the stream draws, the
#: hidden friction's draw with its pressure-field fit, and the cell weights with the limit-set hull
PHASES = ("forces", "physics", "cells", "reference", "post", "reset_draws", "reset_fit", "reset_weights")
FORCES, PHYSICS, CELLS, REFERENCE, POST, RESET_DRAWS, RESET_FIT, RESET_WEIGHTS = range(len(PHASES))


@intrinsic
def _ticks(typingctx):
    """The CPU's time stamp counter (``llvm.readcyclecounter``)."""

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        return builder.call(cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter"), [])

    return types.int64(), codegen


def phase_start(timers: Any) -> int:
    """A time stamp for :func:`phase_add` (0 without timers)."""
    return 0


def phase_add(timers: Any, b: int, k: int, t0: int) -> None:
    """Add the ticks since ``t0`` to ``timers[b, k]`` (nothing without timers)."""


@overload(phase_start)
def _phase_start(timers):
    if isinstance(timers, types.NoneType):
        return lambda timers: 0
    return lambda timers: _ticks()


@overload(phase_add)
def _phase_add(timers, b, k, t0):
    if isinstance(timers, types.NoneType):
        return lambda timers, b, k, t0: None

    def impl(timers, b, k, t0):
        timers[b, k] += _ticks() - t0

    return impl


@njit(cache=True)
def _now() -> int:
    return _ticks()


def ticks_per_second(seconds: float = 0.05) -> float:
    """The time stamp counter's rate, measured against ``time.perf_counter`` over ``seconds``."""
    _now()  # compiled or loaded before the clock starts
    t0, c0 = time.perf_counter(), _now()
    while time.perf_counter() - t0 < seconds:
        pass
    return (_now() - c0) / (time.perf_counter() - t0)


def attach(core: Any) -> np.ndarray:
    """Switch ``core`` (a ``CoopPushCore``) to the counting kernels; returns its counters
    ``(B, len(PHASES))`` (int64 ticks, zeroed; they accumulate over steps and resets)."""
    core._phase_timers = np.zeros((core.num_envs, len(PHASES)), dtype=np.int64)
    core._entries.clear()
    core._bundle()
    return core._phase_timers


def detach(core: Any) -> None:
    """Back to the default kernels (no counters)."""
    core._phase_timers = None
    core._entries.clear()
    core._bundle()
