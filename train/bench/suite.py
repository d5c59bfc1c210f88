"""``coop-push bench``'s run: every figure of ours (:mod:`train.bench.ours`), the peers
(:mod:`train.bench.peers`) if asked, the ratios ours / peer and the performance targets, as one
JSON-able result (:func:`run_benchmarks`) with the machine it ran on (:mod:`train.bench.machine`).

A figure that fails (a peer not installed, say) is reported under ``errors`` and does not hide the
others. Every rate is the best of three timed chunks (:func:`train.bench.timing.time_rate`) after a
warm-up that compiles the numba kernels; each chunk runs for ``seconds / 3`` (``quick``: 0.1 s
figures for tests).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from typing import Any

from train.bench import ours as our_figures
from train.bench import peers as peer_figures
from train.bench.machine import machine_info
from train.bench.timing import CHUNKS

__all__ = ["OUR_TARGETS", "all_targets", "run_benchmarks"]

#: the targets of our own figures: figure -> (description, threshold); met when value >= threshold
OUR_TARGETS: dict[str, tuple[str, float]] = {
    "baseline_env_steps_per_s": ("baseline policy + core env-steps/s at B", 20_000.0),
    "coordination_batched_per_s": ("fast coordination solver decisions/s, batched", 50_000.0),
    "coordination_vs_cvxpy": ("fast solver (batched) / cvxpy decisions/s", 100.0),
}


def all_targets() -> dict[str, tuple[str, float]]:
    """Every target: the peers' ratios that have one (:data:`train.bench.peers.PEERS`, read when
    called, so a peer added to the table brings its target), then ours."""
    return {**{r.key: (r.what, r.target) for p in peer_figures.PEERS for r in p.ratios if r.target is not None},
            **OUR_TARGETS}


def _try(errors: dict[str, str], name: str, fn: Callable[[], Any]) -> Any:
    try:
        return fn()
    except ImportError as exc:
        errors[name] = f"not available: {exc}"
    except Exception as exc:  # noqa: BLE001 - a failing figure must not hide the others
        errors[name] = f"{type(exc).__name__}: {exc}"
    return None


def _log(verbose: bool, msg: str) -> None:
    if verbose:
        print(msg, file=sys.stderr, flush=True)


def _rate(d: dict[str, Any] | None) -> float | None:
    return None if d is None else d["per_s"]


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a and b else None


def run_benchmarks(batch: int = 4096, seconds: float = 1.0, peers: bool = False,
                   quick: bool = False, verbose: bool = False, seed: int = 0) -> dict[str, Any]:
    """Run every figure (and the peers if ``peers``) and return one JSON-able dict."""
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ValueError(f"batch must be a positive int, got {batch!r}")
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a positive number, got {seconds!r}")
    errors: dict[str, str] = {}
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    t_start = time.perf_counter()
    _log(verbose, "warming up numba kernels ...")
    o = our_figures
    o.warm_up(seed)
    ours: dict[str, Any] = {}
    _log(verbose, "parallel_env ...")
    ours["parallel_env"] = _try(errors, "parallel_env", lambda: o.bench_parallel_env(seconds, seed))
    _log(verbose, f"core B={batch} ...")
    ours["core"] = _try(errors, "core", lambda: o.bench_core(batch, seconds, seed))
    ours["core_step_only"] = None if ours["core"] is None else ours["core"].pop("step_only")
    _log(verbose, "vector env ...")
    ours["vector_env"] = _try(errors, "vector_env", lambda: o.bench_vector_env(batch, seconds, seed))
    _log(verbose, "baseline policy ...")
    ours["baseline"] = _try(errors, "baseline", lambda: o.bench_baseline(batch, seconds, seed))
    _log(verbose, "coordination ...")
    ours["coordination"] = _try(errors, "coordination", lambda: o.bench_coordination(batch, seed, quick))
    _log(verbose, "memory ...")
    ours["memory"] = _try(errors, "memory",
                          lambda: o.bench_memory(max(batch, 128), min(64, max(batch, 128) // 2)))
    _log(verbose, "scaling ...")
    ours["scaling"] = _try(errors, "scaling", lambda: o.bench_scaling(batch, seconds, quick))

    peer: dict[str, Any] = {}
    ratios: dict[str, float | None] = {}
    for p in peer_figures.PEERS if peers else ():
        bad = [r.ours for r in p.ratios if r.ours not in ours]
        if bad:
            raise ValueError(f"peer {p.key!r}: its ratios divide our figures {bad}, which are not among {tuple(ours)}")
        _log(verbose, f"peer {p.label(None, batch)} ...")
        peer[p.key] = _try(errors, p.key, lambda p=p: p.run(batch, seconds, seed))
        if p.key in errors and errors[p.key].startswith("not available"):
            errors[p.key] += f" (install the peers with `{peer_figures.BENCH_INSTALL_HINT}`)"
        for r in p.ratios:
            ratios[r.key] = _ratio(_rate(ours[r.ours]), _rate(peer[p.key]))
    c = ours["coordination"] or {}
    batched = c.get("fast_batched_per_s")
    ratios["coordination_vs_cvxpy"] = _ratio(batched, c.get("cvxpy_per_s"))
    values = {**ratios, "baseline_env_steps_per_s": _rate(ours["baseline"]),
              "coordination_batched_per_s": batched}
    targets = {k: {"what": what, "target": thr, "value": values.get(k),
                   "met": None if values.get(k) is None else bool(values[k] >= thr)}
               for k, (what, thr) in all_targets().items() if k in values}
    return {"command": "coop-push bench", "machine": {**machine_info(), "load_average_1min": load0},
            "settings": {"batch": batch, "seconds": seconds, "quick": quick, "peers": peers,
                         "chunks": CHUNKS, "seed": seed},
            "ours": ours, "peers": peer, "ratios": ratios, "targets": targets, "errors": errors,
            "wall_seconds": time.perf_counter() - t_start}
