"""Benchmark of the force-coordination solvers (paper eq. 37): decisions per second side by side.

Used by ``coop-push bench`` (:func:`train.bench.ours.bench_coordination`); run alone with
``python -c "from train.bench.coordination import benchmark; print(benchmark())"``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

import coop_env
from baselines.coordination import minimax_distribution, minimax_distribution_cvxpy, qp_distribution

__all__ = ["benchmark"]


def _paper_problem(n: int, seed: int, contacts: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Grasp on the paper's triangle (default: the paper's contacts, eq. 38-42, read
    geometry-consistently), random orientations and wrenches."""
    grasp = coop_env.make_grasp(coop_env.paper_triangle(), contacts,
                                require_force_closure=False)
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.pi, np.pi, n)
    G = coop_env.grasp_matrix(grasp.W, theta)
    w = rng.normal(size=(n, 3)) * np.array([10.0, 10.0, 0.5])
    return G, w


def _rate(fn, count: int, budget: float = 0.3) -> float:
    """Median calls-per-second rate times ``count`` over repeats filling ``budget`` seconds."""
    rates, start = [], time.perf_counter()
    while not rates or time.perf_counter() - start < budget:
        t0 = time.perf_counter()
        fn()
        rates.append(count / (time.perf_counter() - t0))
    return float(np.median(rates))


def benchmark(
    n: int = 4096, seed: int = 0, n_single: int = 500, n_cvxpy: int = 200,
    mu_f: float = 0.8, f_max: float | None = 30.0, contacts: Any = None,
) -> dict[str, float]:
    """Coordination decisions per second (eq. 37) on the paper's three-finger grasp (or
    ``contacts`` on the paper triangle, as for :func:`coop_env.make_grasp`), random
    orientations and wrenches (forces ~ N(0, 10 N), torque ~ N(0, 0.5 N m); with ``f_max=30``
    about 8 % are unreachable and take the fallback), measured side by side in one run:

    - ``fast_batched_per_s``: :func:`minimax_distribution` on B = n decisions per call;
    - ``fast_single_per_s``: the same, one decision per call (B = 1), ``n_single`` calls;
    - ``cvxpy_per_s``: :func:`minimax_distribution_cvxpy` (compiled beforehand), ``n_cvxpy``
      decisions;
    - ``qp_batched_per_s``: :func:`qp_distribution` batched (the least-squares ablation);

    with the ratios to cvxpy and the largest objective difference to cvxpy. Rates are medians
    over repeats (the machine may be shared)."""
    G, w = _paper_problem(n, seed, contacts)
    res = minimax_distribution(G, w, mu_f, f_max)  # compile / load the numba cache
    qp_distribution(G[:8], w[:8], mu_f, f_max)
    batched = _rate(lambda: minimax_distribution(G, w, mu_f, f_max), n)
    m = min(n_single, n)

    def one_at_a_time() -> None:
        for b in range(m):
            minimax_distribution(G[b], w[b], mu_f, f_max)

    single = _rate(one_at_a_time, m)
    qp = _rate(lambda: qp_distribution(G, w, mu_f, f_max), n)
    k = min(n_cvxpy, n)
    warm = [0] + [int(i) for i in np.flatnonzero(~res.reachable)[:1]]
    minimax_distribution_cvxpy(G[warm], w[warm], mu_f, f_max)  # compile all problems once
    t0 = time.perf_counter()
    ref = minimax_distribution_cvxpy(G[:k], w[:k], mu_f, f_max)
    cvx = k / (time.perf_counter() - t0)
    agree = float(np.max(np.abs(ref.max_normal - res.max_normal[:k])))
    return {
        "fingers": float(G.shape[2] // 2),
        "batch": float(n),
        "unreachable_fraction": float(1.0 - res.reachable.mean()),
        "fast_batched_per_s": batched,
        "fast_single_per_s": single,
        "cvxpy_per_s": cvx,
        "qp_batched_per_s": qp,
        "ratio_batched_vs_cvxpy": batched / cvx,
        "ratio_single_vs_cvxpy": single / cvx,
        "max_abs_objective_diff_vs_cvxpy": agree,
    }
