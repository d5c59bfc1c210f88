"""Where an env-step's time goes: the per-phase counters of the step and reset kernels.

Steps ``CoopPushCore(B, quadrature=q)`` as ``coop-push bench`` does (random actions, the done envs
reset after each step) with the phase counters attached (``coop_env.phase_timers``), and prints per
quadrature level the CPU microseconds per env-step of each phase (summed over the threads), the
wall time per env-step of the step and reset calls, and what the counted phases leave of
``wall x threads`` (the threading layer's scheduling and idle threads, the Python call, the
observation copy). The intercept of a least-squares line through the levels against their cell
counts splits each phase into a part that does not depend on the cells and one per cell. The
counters add a time-stamp read around each phase (most of them around each pass over the cells),
so the uncounted wall time of the same loop is printed beside them. Used by docs/performance.md
("Where the fixed cost goes")::

    python docs/fixed_cost.py                          # B = 4096, quadrature 4 6 8 12
    NUMBA_THREADING_LAYER=workqueue python docs/fixed_cost.py --json
    python docs/fixed_cost.py --serial                 # thread CPU time of the serial kernels only

``--serial`` needs no counters, so it also runs against an older checkout of ``coop_env`` (put it
first on ``PYTHONPATH``) for a before/after comparison that other load disturbs little.
"""

from __future__ import annotations

import argparse
import json
import time

import numba
import numpy as np

import coop_env.core as core_module
from coop_env import CoopPushCore


def _loop(core: CoopPushCore, pool: list[np.ndarray], steps: int) -> tuple[float, float]:
    """``steps`` steps under the pooled actions, resetting the done envs; (step, reset) seconds."""
    t_step = t_reset = 0.0
    for i in range(steps):
        t0 = time.perf_counter()
        core.step(pool[i % len(pool)])
        t1 = time.perf_counter()
        t_step += t1 - t0
        if core.done.any():
            core.reset(env_ids=np.flatnonzero(core.done))
            t_reset += time.perf_counter() - t1
    return t_step, t_reset


def _warm(core: CoopPushCore, pool: list[np.ndarray]) -> None:
    """Every kernel the loop runs compiled or loaded: a few steps, a threaded and a serial reset."""
    _loop(core, pool, 3)
    for n in (core.num_envs, 1):
        core.reset(env_ids=np.arange(n))


def measure(B: int, quadrature: int, steps: int, seed: int = 0) -> dict[str, float]:
    """Microseconds per env-step: each phase's CPU time, the loop's wall time (uncounted and
    counted), and the wall x threads the counted phases leave."""
    rng = np.random.default_rng(seed)
    core = CoopPushCore(B, quadrature=quadrature)
    pool = [rng.uniform(-1.0, 1.0, (B, core.n_fingers, 2)) for _ in range(8)]
    core.reset(seed=seed)
    _warm(core, pool)
    plain_step, plain_reset = _loop(core, pool, steps)
    from coop_env import phase_timers

    counters = phase_timers.attach(core)
    _warm(core, pool)
    counters[:] = 0
    step_s, reset_s = _loop(core, pool, steps)
    tps = phase_timers.ticks_per_second()
    n = B * steps
    out = {"n_cells": int(core.quad.n_cells), "threads": numba.get_num_threads() if B >= 64 else 1}
    out.update({k: 1e6 * float(v) / tps / n for k, v in zip(phase_timers.PHASES, counters.sum(axis=0))})
    out["wall_step"], out["wall_reset"] = 1e6 * plain_step / n, 1e6 * plain_reset / n
    out["counted_wall_step"], out["counted_wall_reset"] = 1e6 * step_s / n, 1e6 * reset_s / n
    step_phases = out["forces"] + out["physics"] + out["reference"] + out["post"]
    reset_phases = out["reset_draws"] + out["reset_fit"] + out["reset_weights"]
    out["step_outside"] = out["threads"] * out["counted_wall_step"] - step_phases
    out["reset_outside"] = out["threads"] * out["counted_wall_reset"] - reset_phases
    return out


def serial_cpu(B: int, quadrature: int, steps: int, seed: int = 0) -> dict[str, float]:
    """Thread CPU microseconds per env-step of the serial step kernel and of the resets (medians
    over ``steps`` steps of the same loop), one thread."""
    old = core_module.PARALLEL_MIN_BATCH
    core_module.PARALLEL_MIN_BATCH = 10**9
    try:
        rng = np.random.default_rng(seed)
        core = CoopPushCore(B, quadrature=quadrature)
        pool = [rng.uniform(-1.0, 1.0, (B, core.n_fingers, 2)) for _ in range(8)]
        core.reset(seed=seed)
        _warm(core, pool)
        step, reset = [], []
        for i in range(steps):
            t0 = time.thread_time()
            core.step(pool[i % len(pool)])
            t1 = time.thread_time()
            core.reset(env_ids=np.flatnonzero(core.done))
            step.append(t1 - t0)
            reset.append(time.thread_time() - t1)
        return {"n_cells": int(core.quad.n_cells), "threads": 1, "cpu_step": 1e6 * float(np.median(step)) / B,
                "cpu_reset": 1e6 * float(np.median(reset)) / B}
    finally:
        core_module.PARALLEL_MIN_BATCH = old


def fixed_parts(rows: list[dict[str, float]]) -> dict[str, tuple[float, float]]:
    """Per quantity, (intercept, slope per 100 cells) of a least-squares line against the cells."""
    cells = np.array([r["n_cells"] for r in rows], dtype=float)
    keys = [k for k in rows[0] if k not in ("n_cells", "threads")]
    fit = {}
    for k in keys:
        slope, icept = np.polyfit(cells, [r[k] for r in rows], 1)
        fit[k] = (float(icept), float(100.0 * slope))
    return fit


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--levels", type=int, nargs="*", default=[4, 6, 8, 12])
    p.add_argument("--steps", type=int, default=40, help="timed steps per level")
    p.add_argument("--serial", action="store_true", help="only the serial kernels' thread CPU time")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    rows = [(serial_cpu if a.serial else measure)(a.batch, q, a.steps) for q in a.levels]
    fit = fixed_parts(rows) if len(rows) > 1 else {}
    layer = None if a.serial else numba.threading_layer()
    res = {"batch": a.batch, "threading_layer": layer, "levels": dict(zip(a.levels, rows)), "fixed": fit}
    if a.json:
        print(json.dumps(res))
        return
    keys = [k for k in rows[0] if k not in ("n_cells", "threads")]
    print(f"B = {a.batch}, threading layer {res['threading_layer']}, {rows[0]['threads']} threads; "
          "us per env-step (phases and cpu_*: CPU time over all threads)")
    heads = [f"q={q} ({r['n_cells']})" for q, r in zip(a.levels, rows)]
    print(f"{'':20s}" + "".join(f"{h:>14s}" for h in heads)
          + (f"{'fixed':>10s}{'/100 cells':>12s}" if fit else ""))
    for k in keys:
        line = f"{k:20s}" + "".join(f"{r[k]:14.3f}" for r in rows)
        print(line + (f"{fit[k][0]:10.3f}{fit[k][1]:12.3f}" if fit else ""))


if __name__ == "__main__":
    main()
