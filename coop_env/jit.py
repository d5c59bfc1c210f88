"""Calling compiled numba kernels without numba's per-call type dispatch."""

from __future__ import annotations

from typing import Any

__all__ = ["entry_point"]


def entry_point(kernel: Any, args: tuple) -> Any:
    """The compiled entry of ``kernel`` for the types of ``args`` (compiled or loaded from the
    cache if needed). Calling it skips numba's per-call type dispatch, which costs ~7 us per step
    for the bundles at B = 1 (typing each array of a namedtuple in Python); it must only get
    arguments of exactly these types (the core passes its own arrays, of fixed dtypes and layouts).
    Under a profiler the core calls the dispatcher instead, so profiles show the kernels' source."""
    if not hasattr(kernel, "overloads"):  # NUMBA_DISABLE_JIT: a plain function
        return kernel
    sig = tuple(kernel.typeof_pyval(a) for a in args)
    kernel.compile(sig)
    return getattr(kernel.overloads.get(sig), "entry_point", None) or kernel
