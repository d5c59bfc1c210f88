"""What this CPU allows: float32 peak rates, against which docs/performance.md reads the core's rate.

Measures, on one thread and on all of numba's threads:

- a bare float32 matrix product (torch ``mm``, n x n x n; numpy ``matmul`` with its own BLAS threads),
- a float32 FMA loop: 16 independent 8-wide chains ``x = x * a + b`` held in registers (numba,
  vectorised by LLVM for the host's widest vectors: ymm on AVX2, zmm on AVX-512 CPUs),
- the same loop with a reciprocal square root per element, ``x = x * a + 1/sqrt(x * x + b)`` under
  ``fastmath`` (what the friction cell pass does per cell: ``vrsqrtps`` and one Newton step),
- the friction cell pass itself (``physics._dissipation_terms``) on K cells, repeated,

and prints them in GFLOP/s (an add, multiply or comparison counts 1, a fused multiply-add 2, a square
root or division 1, the reciprocal square root 2), with the machine's label. Used by
docs/performance.md ("The physical limit")::

    python docs/peak_flops.py            # table
    python docs/peak_flops.py --json     # one JSON object
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import numba
import numpy as np
from numba import njit, prange

#: float32 lanes of the FMA loop: 12 independent 8-wide chains (enough to cover an FMA's latency on
#: both FMA ports of an AVX2 core, few enough to stay in its 16 vector registers)
LANES = 96
#: elements of the rsqrt loop's array (L1-resident)
RSQRT_N = 1024
#: float32 operations per element and repetition of the two loops (FMA = 2; rsqrt = 2: sqrt + divide)
FMA_FLOPS = 2
RSQRT_FLOPS = 2 + 2 + 1  # x * x + b (FMA), 1/sqrt, sum
#: float32 operations per cell of the friction cell pass (physics._dissipation_terms), counted from
#: its source: twist at the cell (4), |u|^2 + e (4), 1/sqrt (2), objective (3), gradient (4 + 6),
#: Hessian weights (3), six Hessian sums (4 + 4 + 3 + 5 + 5 + 9)
CELL_FLOPS = 56


@njit(fastmath=True, cache=True, error_model="numpy")
def _fma_loop(x0, a, b, reps):
    x = np.empty(LANES, dtype=np.float32)  # a fixed-size local block: LLVM keeps it in registers
    for k in range(LANES):
        x[k] = x0[k]
    for _ in range(reps):
        for k in range(LANES):
            x[k] = x[k] * a + b
    s = np.float32(0.0)
    for k in range(LANES):
        s += x[k]
    return s


@njit(fastmath=True, cache=True, error_model="numpy")
def _rsqrt_loop(x, a, b, reps):
    # a reduction over an array, vectorised like the cell pass (vrsqrtps and one Newton step)
    s = np.float32(0.0)
    one = np.float32(1.0)
    for _ in range(reps):
        for k in range(x.shape[0]):
            s += one / math.sqrt(x[k] * x[k] + b)
        b += a
    return s


@njit(fastmath=True, cache=True, error_model="numpy", parallel=True)
def _fma_par(xs, a, b, reps):
    s = np.float32(0.0)
    for t in prange(xs.shape[0]):
        s += _fma_loop(xs[t], a, b, reps)
    return s


@njit(fastmath=True, cache=True, error_model="numpy", parallel=True)
def _rsqrt_par(xs, a, b, reps):
    s = np.float32(0.0)
    for t in prange(xs.shape[0]):
        s += _rsqrt_loop(xs[t], a, b, reps)
    return s


def _best(fn, calls: int = 5) -> float:
    """Best wall time of ``calls`` calls (after one warm-up call)."""
    fn()
    best = math.inf
    for _ in range(calls):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def loop_rates(threads: int, seconds: float = 0.2) -> dict[str, float]:
    """GFLOP/s of the FMA and rsqrt loops on ``threads`` threads (one register-resident block each)."""
    numba.set_num_threads(threads)
    a, b = np.float32(0.999), np.float32(1e-3)
    out = {}
    for name, par, per, n in (("fma", _fma_par, FMA_FLOPS, LANES), ("rsqrt", _rsqrt_par, RSQRT_FLOPS, RSQRT_N)):
        xs = np.full((threads, n), 0.5, dtype=np.float32)
        reps = 1000
        par(xs, a, b, reps)
        while _best(lambda: par(xs, a, b, reps), 1) < seconds:  # noqa: B023
            reps *= 2
        t = _best(lambda: par(xs, a, b, reps))  # noqa: B023
        out[name] = per * n * reps * threads / t / 1e9
    return out


def gemm_rates(n: int, threads: int) -> dict[str, float]:
    """GFLOP/s (2 n^3 per product) of torch's float32 ``mm`` on ``threads`` threads, if torch is there."""
    out = {}
    try:
        import torch
    except ImportError:
        return out
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        a, b = torch.rand(n, n), torch.rand(n, n)
        out["torch_mm"] = 2 * n**3 / _best(lambda: torch.mm(a, b)) / 1e9
    finally:
        torch.set_num_threads(old)
    return out


def cell_pass_rate(cells: int, reps: int = 20000) -> float:
    """GFLOP/s of the friction cell pass itself on ``cells`` cells, one thread (``CELL_FLOPS`` per cell)."""
    from coop_env.physics import _dissipation_terms

    rng = np.random.default_rng(0)
    rx, ry = (rng.uniform(-0.05, 0.05, cells).astype(np.float32) for _ in range(2))
    c = rng.uniform(0.0, 0.05, cells).astype(np.float32)

    @njit(cache=False)
    def run(n):
        s = 0.0
        for i in range(n):
            d = _dissipation_terms(0.01 + 1e-9 * i, -0.02, 0.3, rx, ry, c, 1e-5, 1e-10)
            s += d[0] + d[1] + d[2] + d[3] + d[4] + d[5] + d[6] + d[7] + d[8] + d[9]  # every sum used
        return s

    t = _best(lambda: run(reps))
    return CELL_FLOPS * cells * reps / t / 1e9


def machine() -> dict[str, object]:
    cpu, flags = platform.processor() or platform.machine(), ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name") and cpu == (platform.processor() or platform.machine()):
                    cpu = line.split(":", 1)[1].strip()
                if line.startswith("flags"):
                    flags = line
                    break
    except OSError:
        pass
    ext = [e for e in ("avx512f", "avx2", "fma") if f" {e}" in flags]
    import llvmlite.binding as llvm

    return {"cpu": cpu, "llvm_cpu": llvm.get_host_cpu_name(), "extensions": ext, "cpus": os.cpu_count(),
            "numba_threads": numba.config.NUMBA_NUM_THREADS}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1024, help="matrix size of the GEMM")
    p.add_argument("--cells", type=int, default=192, help="cells of the friction pass (quadrature 8: 192)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args()
    res: dict[str, object] = {"machine": machine()}
    nt = numba.config.NUMBA_NUM_THREADS
    for t in sorted({1, nt}):
        res[f"threads_{t}"] = {**loop_rates(t), **gemm_rates(a.n, t)}
    res["cell_pass_1_thread"] = cell_pass_rate(a.cells)
    res["cells"] = a.cells
    if a.json:
        print(json.dumps(res, indent=1))
        return
    m = res["machine"]
    print(f"{m['cpu']} ({m['llvm_cpu']}, {'/'.join(m['extensions'])}), {m['cpus']} CPUs; float32 GFLOP/s")
    print(f"{'threads':>8} {'FMA loop':>10} {'rsqrt loop':>11} {'torch mm':>10}")
    for t in sorted({1, nt}):
        r = res[f"threads_{t}"]
        print(f"{t:>8} {r['fma']:>10.1f} {r['rsqrt']:>11.1f} {r.get('torch_mm', float('nan')):>10.1f}")
    print(f"friction cell pass, K = {a.cells}, 1 thread: {res['cell_pass_1_thread']:.1f} GFLOP/s "
          f"({CELL_FLOPS} flops per cell)")


if __name__ == "__main__":
    main()
