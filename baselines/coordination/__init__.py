"""Force coordination: split the wrench among the fingers (paper Section III-B, eq. 36-37).

Given the world-frame grasp matrix ``G = R(theta) [W_1 ... W_N]`` (eq. 36; columns per finger:
normal then tangential, see :func:`coop_env.grasp_matrix`) and the wrench ``u_bar`` of the
H-infinity controller (eq. 27), the paper's minimax coordination (eq. 37) is

    min_F  s = max_i F_in
    s.t.   mu_f F_in - |F_it| >= 0,  F_in >= 0,  (optionally F_in <= F_max),  G F = u_bar.

Writing each finger force as a nonnegative combination of its two friction-cone edges,
``(F_in, F_it) = lam_i+ (1, mu_f) + lam_i- (1, -mu_f)``, turns eq. 37 into a small linear program
in ``lam >= 0`` and ``s`` (the "slack variable" formulation the paper mentions).

Public functions (all batched over B decisions, all returning :class:`CoordinationResult`):

- :func:`minimax_distribution`: the fast exact solver (a compiled dense simplex with a
  lexicographic objective, one tiny LP per decision; no iteration tolerance, the answer is a
  vertex of the LP). About 2 us per decision and core (several 100k decisions/s on one core;
  batches of 256 decisions or more are spread over numba's threads) and about 15 us per call
  for B = 1; cvxpy takes 2-4 ms per decision.
- :func:`minimax_distribution_cvxpy`: the reference formulation in cvxpy (parameterised, DPP,
  compiled once per finger count and ``f_max is None``).
- :func:`qp_distribution`: the ablation of the authors' earlier centralized planner, minimum sum
  of squared finger forces under the same constraints (exact primal active-set method).

Unreachable wrenches (``F_max`` binding, or a grasp that is not force-closure, e.g. two
fingers): every solver returns the *closest reachable wrench* under the criterion documented in
:func:`minimax_distribution` (weighted infinity norm of the wrench error, then the minimax normal
force) and sets ``reachable=False``.

Layout (one job per module; this module is the public API):

- :mod:`.problem`: input validation (``ValueError`` naming the argument), :class:`CoordinationResult`,
  the error weights and ``REACH_TOL``;
- :mod:`.simplex`: the compiled dense simplex of :func:`minimax_distribution`;
- :mod:`.active_set`: the compiled active-set QP of :func:`qp_distribution`;
- :mod:`.reference`: the HiGHS slow path and :func:`minimax_distribution_cvxpy`.

The benchmark of the three solvers lives with the other benchmarks, in
:mod:`train.bench.coordination` (``coop-push bench``).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from .active_set import qp_kernel, qp_kernel_parallel
from .problem import REACH_TOL, CoordinationResult, as_batch, make_result, torque_length, wrench_error
from .reference import cvxpy_problems as _cvxpy_problems  # noqa: F401  (the tests reach it here)
from .reference import linprog_row, minimax_distribution_cvxpy
from .simplex import PARALLEL_MIN_DECISIONS, minimax_kernel, minimax_kernel_parallel

__all__ = [
    "CoordinationResult",
    "REACH_TOL",
    "minimax_distribution",
    "minimax_distribution_cvxpy",
    "least_max_normal",
    "qp_distribution",
    "torque_length",
    "wrench_error",
]


def minimax_distribution(
    G: Any, wrench: Any, mu_f: Any, f_max: Any = None, torque_len: Any = None
) -> CoordinationResult:
    """Minimax force coordination (paper eq. 36-37) for a batch of B decisions, exact.

    Solves ``min s = max_i F_in`` s.t. ``|F_it| <= mu_f F_in``, ``F_in >= 0``, ``G F = u_bar``
    and, when ``f_max`` is given, ``F_in <= f_max``.

    Args:
        G: (B, 3, 2N) world-frame grasp matrices ``R(theta) W`` (eq. 36), columns per finger
            normal then tangential; a single (3, 2N) matrix is broadcast over the batch.
        wrench: (B, 3) desired wrench ``u_bar = (F_OX, F_OY, T_O)`` (eq. 27); (3,) is one decision.
        mu_f: finger friction coefficient, scalar or (B,), >= 0.
        f_max: optional bound on the normal forces (newtons), scalar or (B,), > 0 (``inf`` is
            the same as ``None``).
        torque_len: optional length (m) that converts torque to force in the fallback criterion,
            scalar or (B,); default :func:`torque_length` (largest contact distance, from G).

    Unreachable wrenches (``f_max`` binding, or a grasp that is not force-closure, e.g. two
    fingers): the result is the **closest reachable wrench**, lexicographically

    1. the least weighted infinity-norm error (newtons; world-frame components)
       ``e(u) = max(|u_bar_x - u_x|, |u_bar_y - u_y|, |u_bar_T - u_T| / torque_len)``,
    2. among those, the least weighted 1-norm error
       ``|u_bar_x - u_x| + |u_bar_y - u_y| + |u_bar_T - u_T| / torque_len`` (so components that
       can be met are not given away up to ``e``),
    3. among those, the least ``max_i F_in`` (eq. 37's objective),
    4. among those, the least ``sum_i F_in`` (tie-break; also applied to reachable wrenches,
       after 3, so the answer is unique in practice),

    each an LP over the optimal face of the previous ones. Such rows have ``reachable=False``,
    ``wrench`` the achieved ``G F`` and ``residual = e(G F)``. A reachable wrench has 1 = 2 = 0
    and 3 is eq. 37 itself. The default ``torque_len`` (about 0.058 m on the paper grasp) makes
    1 N m of torque error count like 17 N of force error.

    Algorithm: each finger force is a nonnegative combination of its two friction-cone edges,
    so eq. 37 is an LP with 3N+12 columns; a compiled dense simplex solves the four objectives
    lexicographically from a basis that is feasible by construction (no phase 1), Dantzig pricing
    with Bland's rule after 50 pivots (no cycling). The answer is a vertex (exact up to rounding;
    no iteration tolerance). Zero wrench gives zero forces. Each later objective is applied
    exactly on the optimal face of the earlier ones; in ill-conditioned grasps (contacts
    micrometres apart) an LP solver with feasibility tolerances can report a max normal force
    lower by ~1e-5 relative at the price of a ~1e-12 larger wrench error.

    Returns:
        :class:`CoordinationResult` with arrays of leading dimension B.

    Raises:
        ValueError: wrong shapes, non-finite ``G``/``wrench``, negative ``mu_f``, non-positive
            ``f_max`` (the message names the argument).
    """
    Ga, wa, mu, fm, d = as_batch(G, wrench, mu_f, f_max, torque_len)
    forces, t_star = _minimax_core(Ga, wa, mu, fm, d)
    return make_result(Ga, wa, forces, d, t_star)


def _minimax_core(Ga, wa, mu, fm, d):
    """The compiled solve on validated arrays; returns forces (B, N, 2) and t* (B,)."""
    B, _, N2 = Ga.shape
    forces = np.empty((B, N2 // 2, 2))
    t_star = np.empty(B)
    status = np.empty(B, np.int64)
    fm_arr = fm if fm is not None else mu
    if B >= PARALLEL_MIN_DECISIONS:
        chunks = min(B, 4 * numba.get_num_threads())
        minimax_kernel_parallel(Ga, wa, mu, fm_arr, fm is not None, d, forces, t_star, status, chunks)
    else:
        minimax_kernel(Ga, wa, mu, fm_arr, fm is not None, d, forces, t_star, status)
    bad = np.flatnonzero(status != 0)
    if bad.size:  # never seen in testing; keep the answer exact through HiGHS
        for b in bad:
            forces[b], t_star[b] = linprog_row(
                Ga[b], wa[b], mu[b], None if fm is None else fm[b], d[b]
            )
    return forces, t_star


def qp_distribution(
    G: Any, wrench: Any, mu_f: Any, f_max: Any = None, torque_len: Any = None
) -> CoordinationResult:
    """Minimum sum of squared finger forces, ``min sum_i F_in^2 + F_it^2`` under the constraints
    of eq. 37 (the criterion of the authors' earlier centralized planner; an ablation of the
    minimax objective).

    Same arguments and result as :func:`minimax_distribution`. An unreachable wrench is first
    replaced by the closest reachable wrench of :func:`minimax_distribution` (same documented
    criterion), which is then distributed by least squares.

    Algorithm (exact, batched, compiled with numba): a primal active-set method (Nocedal and
    Wright, Alg. 16.3) on ``F`` itself (2N variables; per finger ``-F_n <= 0``,
    ``+-F_t - mu_f F_n <= 0`` and optionally ``F_n <= f_max``), started from the feasible minimax
    forces with an empty working set; each iterate is a small projection, the last one the KKT
    point (checked against cvxpy/Clarabel to 1e-7 relative). About twice the cost of
    :func:`minimax_distribution` (which it calls first): roughly 3-4 us per decision batched on
    one core. A decision whose working set turns singular keeps the (feasible) minimax forces;
    this was not observed in randomized tests with 1-6 fingers.
    """
    Ga, wa, mu, fm, d = as_batch(G, wrench, mu_f, f_max, torque_len)
    f0, t0 = _minimax_core(Ga, wa, mu, fm, d)
    mm = make_result(Ga, wa, f0, d, t0)
    B, _, N2 = Ga.shape
    target = np.ascontiguousarray(mm.wrench)
    x0 = np.ascontiguousarray(mm.forces.reshape(B, N2))
    x = np.empty((B, N2))
    status = np.empty(B, np.int64)
    fm_arr = fm if fm is not None else np.zeros(B)
    if B >= PARALLEL_MIN_DECISIONS:
        chunks = min(B, 4 * numba.get_num_threads())
        qp_kernel_parallel(Ga, target, mu, fm_arr, fm is not None, x0, x, status, chunks)
    else:
        qp_kernel(Ga, target, mu, fm_arr, fm is not None, x0, x, status)
    bad = status != 0
    x[bad] = x0[bad]  # rank-deficient working set: keep the (feasible) minimax forces
    forces = x.reshape(B, N2 // 2, 2).copy()
    forces[..., 0] = np.maximum(forces[..., 0], 0.0)
    t_star = np.where(mm.reachable, 0.0, mm.residual)
    return make_result(Ga, wa, forces, d, t_star)


def least_max_normal(W: Any, forces: Any, mu_f: Any, f_max: Any = None) -> np.ndarray:
    """(B,) the least ``max_i F_in`` of any finger forces that apply the same wrench as ``forces``
    (B, N, 2) (``(F_in, F_it)`` per finger) through the body-frame wrench matrix ``W`` (3, 2N):
    eq. 37 for the wrench ``W F`` (eq. 4), by :func:`minimax_distribution`. ``forces`` inside the
    cone ``mu_f`` (scalar or (B,)) and under ``f_max`` are one such distribution, so the result is
    at most their own max normal force; the world frame (``G = R(theta) W``, eq. 36) gives the same."""
    F = np.asarray(forces, dtype=float)
    if F.ndim != 3 or F.shape[2] != 2:
        raise ValueError(f"forces must have shape (B, N, 2), got {F.shape}")
    F = F.reshape(len(F), -1)
    return minimax_distribution(W, F @ np.asarray(W, dtype=float).T, mu_f, f_max).max_normal
