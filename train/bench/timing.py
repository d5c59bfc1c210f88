"""The benchmarks' clock: rates as the best of a few timed chunks (the ``timeit`` convention: on a
shared machine the fastest chunk is the least disturbed one), after a warm-up; and how a rate reads."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["CHUNKS", "time_rate", "figure", "format_rate"]

#: timed chunks per figure
CHUNKS = 3


def time_rate(fn: Callable[[], Any], seconds: float, warmup: int = 2) -> dict[str, float]:
    """Call ``fn`` ``warmup`` times, then in ``CHUNKS`` chunks of ``seconds / CHUNKS`` each (at
    least 2 calls per chunk). Returns ``calls_per_s`` (best chunk), ``median_calls_per_s``,
    ``calls`` (total timed) and ``seconds`` (total timed)."""
    for _ in range(warmup):
        fn()
    rates, calls, total = [], 0, 0.0
    chunk = seconds / CHUNKS
    for _ in range(CHUNKS):
        n = 0
        t0 = time.perf_counter()
        while True:
            fn()
            n += 1
            el = time.perf_counter() - t0
            if el >= chunk and n >= 2:
                break
        rates.append(n / el)
        calls += n
        total += el
    return {"calls_per_s": max(rates), "median_calls_per_s": float(np.median(rates)),
            "calls": calls, "seconds": total}


def figure(r: dict[str, float], per_call: int = 1, **extra: Any) -> dict[str, Any]:
    """Rate dict -> figure: ``per_s`` (items/s, items = ``per_call`` per call), ``ms_per_call``."""
    med = r.get("median_calls_per_s")
    return {"per_s": r["calls_per_s"] * per_call, "median_per_s": None if med is None else med * per_call,
            "ms_per_call": 1e3 / r["calls_per_s"], "calls": r["calls"], **extra}


def format_rate(x: float | None, unit: str = "") -> str:
    """``1.23M``, ``45.6k``, ``789``, ``1.5`` (``n/a`` for ``None``)."""
    if x is None:
        return "n/a"
    if x >= 1e6:
        s = f"{x / 1e6:.2f}M"
    elif x >= 1e4:
        s = f"{x / 1e3:.1f}k"
    elif x >= 100:
        s = f"{x:.0f}"
    else:
        s = f"{x:.3g}"
    return s + unit
