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
  vertex of the LP). About 2 us per decision batched (several 100k decisions/s on one core)
  and about 15 us per call for B = 1; cvxpy takes 2-4 ms per decision.
- :func:`minimax_distribution_cvxpy`: the reference formulation in cvxpy (parameterised, DPP,
  compiled once per finger count and ``f_max is None``).
- :func:`qp_distribution`: the ablation of the authors' earlier centralized planner, minimum sum
  of squared finger forces under the same constraints (exact primal active-set method).
- :func:`benchmark`: decisions per second of the three, side by side.

Unreachable wrenches (``F_max`` binding, or a grasp that is not force-closure, e.g. two
fingers): every solver returns the *closest reachable wrench* under the criterion documented in
:func:`minimax_distribution` (weighted infinity norm of the wrench error, then the minimax normal
force) and sets ``reachable=False``.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

__all__ = [
    "CoordinationResult",
    "minimax_distribution",
    "minimax_distribution_cvxpy",
    "qp_distribution",
    "torque_length",
    "wrench_error",
    "benchmark",
]

#: A wrench counts as reachable when the weighted infinity-norm error of the best reachable
#: wrench is at most ``REACH_TOL * max(1, |u_bar|_w)`` (newtons).
REACH_TOL = 1e-9

_TOL_D = 1e-10  # reduced-cost tolerance of the simplex
_TOL_P = 1e-10  # smallest pivot element
_MAX_ITER = 500


@dataclass(frozen=True)
class CoordinationResult:
    """Finger forces for a batch of B coordination decisions (eq. 37).

    Attributes:
        forces: (B, N, 2) finger forces ``[F_in, F_it]`` in the contact frames (newtons).
        max_normal: (B,) ``max_i F_in``, the paper's objective (eq. 2, 37).
        reachable: (B,) bool, True when ``G F = u_bar`` holds (within ``REACH_TOL``).
        wrench: (B, 3) the achieved world-frame wrench ``G F`` (= ``u_bar`` when reachable).
        residual: (B,) weighted infinity-norm error ``|u_bar - G F|_w`` (see :func:`wrench_error`).
    """

    forces: np.ndarray
    max_normal: np.ndarray
    reachable: np.ndarray
    wrench: np.ndarray
    residual: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        """(B, N) normal forces ``F_in``."""
        return self.forces[..., 0]

    @property
    def tangential(self) -> np.ndarray:
        """(B, N) tangential forces ``F_it``."""
        return self.forces[..., 1]

    def __len__(self) -> int:
        return int(self.forces.shape[0])


# --------------------------------------------------------------------------------------------
# input validation


def _float_array(x: Any, name: str, shape: str) -> np.ndarray:
    """``x`` as a float64 array (no copy if it already is one), else ``ValueError``."""
    if type(x) is np.ndarray and x.dtype == np.float64:
        return x
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a {shape} array of numbers, got {type(x).__name__}") from exc


def _as_batch(G: Any, wrench: Any, mu_f: Any, f_max: Any, torque_len: Any):
    """Validate and broadcast the inputs; returns float64 contiguous arrays
    ``G (B,3,2N), w (B,3), mu (B,), fmax (B,) or None, d (B,3)`` (weights 1, 1, 1/length)."""
    Ga = _float_array(G, "G", "(B, 3, 2N)")
    if Ga.ndim == 2:
        Ga = Ga[None]
    if Ga.ndim != 3 or Ga.shape[1] != 3 or Ga.shape[2] < 2 or Ga.shape[2] % 2:
        raise ValueError(f"G must have shape (B, 3, 2N) with N >= 1 fingers, got {np.shape(G)}")
    wa = _float_array(wrench, "wrench", "(B, 3)")
    if wa.ndim == 1:
        wa = wa[None]
    if wa.ndim != 2 or wa.shape[1] != 3:
        raise ValueError(f"wrench must have shape (B, 3), got {np.shape(wrench)}")
    B = max(Ga.shape[0], wa.shape[0])
    if Ga.shape[0] not in (1, B) or wa.shape[0] not in (1, B):
        raise ValueError(
            f"G and wrench batch sizes differ: G {Ga.shape} vs wrench {wa.shape}"
        )
    if Ga.shape[0] != B:
        Ga = np.broadcast_to(Ga, (B,) + Ga.shape[1:])
    if wa.shape[0] != B:
        wa = np.broadcast_to(wa, (B, 3))
    Ga = np.ascontiguousarray(Ga)
    wa = np.ascontiguousarray(wa)
    mu = _per_row(mu_f, "mu_f", B, allow_zero=True)
    if f_max is not None and not isinstance(f_max, (bool, np.bool_)):
        try:
            if np.all(np.isposinf(np.asarray(f_max, dtype=float))):
                f_max = None  # f_max = inf: no bound
        except (TypeError, ValueError):
            pass  # reported by _per_row
    fm = None if f_max is None else _per_row(f_max, "f_max", B, allow_zero=False)
    d = np.empty((B, 3))
    bad = _weights(Ga, wa, d)
    if bad == 1:
        raise ValueError("G must be finite (found NaN or inf)")
    if bad == 2:
        raise ValueError("wrench must be finite (found NaN or inf)")
    if torque_len is not None:
        d[:, 2] = 1.0 / _per_row(torque_len, "torque_len", B, allow_zero=False)
    return Ga, wa, mu, fm, d


@njit(cache=True)
def _weights(G, w, d):
    """Error weights (1, 1, 1 / torque_length(G)) per decision; checks G and w are finite
    (returns 1 / 2 when G / w is not)."""
    for b in range(G.shape[0]):
        for k in range(3):
            if not math.isfinite(w[b, k]):
                return 2
            for j in range(G.shape[2]):
                if not math.isfinite(G[b, k, j]):
                    return 1
        r2 = 0.0
        for i in range(G.shape[2] // 2):
            v = G[b, 2, 2 * i] ** 2 + G[b, 2, 2 * i + 1] ** 2
            if v > r2:
                r2 = v
        r = math.sqrt(r2)
        d[b, 0] = 1.0
        d[b, 1] = 1.0
        d[b, 2] = 1.0 / r if r > 1e-12 else 1.0
    return 0


def _per_row(x: Any, name: str, B: int, allow_zero: bool) -> np.ndarray:
    if isinstance(x, (bool, np.bool_)) or (isinstance(x, np.ndarray) and x.dtype == bool):
        raise ValueError(f"{name} must be a number, got the boolean {x!r}")
    if type(x) is float or type(x) is int:  # fast path for plain numbers
        if math.isfinite(x) and (x > 0 or (allow_zero and x == 0)):
            return np.full(B, float(x))
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {x!r}")
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or a (B,) array, got {x!r}") from exc
    if a.ndim > 1 or (a.ndim == 1 and a.shape[0] not in (1, B)):
        raise ValueError(f"{name} must be a scalar or shape ({B},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {x!r}")
    if np.any(a < 0) or (not allow_zero and np.any(a == 0)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}, got {x!r}")
    return np.ascontiguousarray(np.broadcast_to(a, (B,)), dtype=float)


def torque_length(G: np.ndarray) -> np.ndarray:
    """Characteristic length (metres) that weights torque against force in the fallback:
    the largest contact distance ``max_i |L_i|`` from the reference point, read off the torque
    row of ``G`` (``|L_i|^2 = (L_i x n_i)^2 + (L_i x t_i)^2`` for orthonormal ``n_i, t_i``;
    rotation invariant). Falls back to 1 m when all contacts sit at the origin. (B,) array."""
    G = np.asarray(G, dtype=float)
    if G.ndim == 2:
        G = G[None]
    tq = G[:, 2, :]
    r = np.sqrt(tq[:, 0::2] ** 2 + tq[:, 1::2] ** 2).max(axis=1)
    return np.where(r > 1e-12, r, 1.0)


def wrench_error(desired: np.ndarray, achieved: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Weighted infinity norm ``max(|dFx|, |dFy|, |dT| / length)`` in newtons, (B,)."""
    e = np.abs(np.asarray(desired, float) - np.asarray(achieved, float))
    return np.maximum(np.maximum(e[:, 0], e[:, 1]), e[:, 2] / np.asarray(length, float))


@njit(cache=True)
def _finish(G, w, forces, d, t_star, achieved, residual, reachable, max_normal):
    """Achieved wrench ``G F``, weighted error, reachability flag and max normal force."""
    B, N = forces.shape[0], forces.shape[1]
    for b in range(B):
        e = 0.0
        scale = 1.0
        for k in range(3):
            acc = 0.0
            for i in range(N):
                acc += G[b, k, 2 * i] * forces[b, i, 0] + G[b, k, 2 * i + 1] * forces[b, i, 1]
            achieved[b, k] = acc
            ek = abs(w[b, k] - acc) * d[b, k]
            if ek > e:
                e = ek
            sk = abs(w[b, k]) * d[b, k]
            if sk > scale:
                scale = sk
        residual[b] = e
        reachable[b] = t_star[b] <= REACH_TOL * scale
        if reachable[b]:
            for k in range(3):
                achieved[b, k] = w[b, k]
        mx = 0.0
        for i in range(N):
            if forces[b, i, 0] > mx:
                mx = forces[b, i, 0]
        max_normal[b] = mx


def _result(G, w, forces, d, t_star) -> CoordinationResult:
    B = forces.shape[0]
    forces = np.ascontiguousarray(forces, dtype=float)
    achieved, residual = np.empty((B, 3)), np.empty(B)
    reachable, max_normal = np.empty(B, np.bool_), np.empty(B)
    _finish(G, w, forces, d, np.ascontiguousarray(t_star, dtype=float), achieved, residual,
            reachable, max_normal)
    return CoordinationResult(forces, max_normal, reachable, achieved, residual)


# --------------------------------------------------------------------------------------------
# compiled dense simplex (lexicographic objectives)


@njit(cache=True)
def _pivot(T, basis, r, c):
    ncol = T.shape[1]
    inv = 1.0 / T[r, c]
    for j in range(ncol):
        T[r, j] *= inv
    T[r, c] = 1.0
    for i in range(T.shape[0]):
        if i != r:
            f = T[i, c]
            if f != 0.0:
                for j in range(ncol):
                    T[i, j] -= f * T[r, j]
                T[i, c] = 0.0
    basis[r] = c


@njit(cache=True)
def _set_objective(T, basis, cost, m, n):
    for j in range(n + 1):
        T[m, j] = 0.0
    for j in range(n):
        T[m, j] = cost[j]
    for i in range(m):
        cb = cost[basis[i]]
        if cb != 0.0:
            for j in range(n + 1):
                T[m, j] -= cb * T[i, j]


@njit(cache=True)
def _simplex(T, basis, allowed, m, n):
    """Minimise the objective row ``m`` of the canonical tableau ``T``; Dantzig pricing with a
    switch to Bland's rule (no cycling) after 50 pivots. 0 optimal, 1 iteration limit."""
    it = 0
    while it < _MAX_ITER:
        bland = it >= 50
        enter = -1
        best = -_TOL_D
        for j in range(n):
            if allowed[j] and T[m, j] < best:
                enter = j
                if bland:
                    break
                best = T[m, j]
        if enter < 0:
            return 0
        leave = -1
        best_ratio = np.inf
        for i in range(m):
            a = T[i, enter]
            if a > _TOL_P:
                rhs = T[i, n]
                if rhs < 0.0:
                    rhs = 0.0
                ratio = rhs / a
                if leave < 0 or ratio < best_ratio - 1e-13:
                    leave = i
                    best_ratio = ratio
                elif ratio <= best_ratio + 1e-13:
                    if bland:
                        if basis[i] < basis[leave]:
                            leave = i
                            best_ratio = min(ratio, best_ratio)
                    elif a > T[leave, enter]:
                        leave = i
                        best_ratio = min(ratio, best_ratio)
        if leave < 0:
            return 2
        _pivot(T, basis, leave, enter)
        it += 1
    return 1


@njit(cache=True)
def _minimax_kernel(G, w, mu, fmax, has_fmax, d, forces, t_out, status):
    """Per decision, the LP (variables >= 0)::

        lam (2N) | s | ep (3) | em (3) | t | r (3) | sigma (N) | phi
        E lam + ep - em = w              (wrench, E = cone-edge wrenches of G)
        d_k (ep_k + em_k) - t + r_k = 0  (weighted error <= t)
        lam_i+ + lam_i- - s + sigma_i = 0 (F_in <= s)
        s + phi = f_max                  (optional)

    solved lexicographically: min t (weighted infinity-norm error), then the weighted 1-norm
    error ``sum_k d_k (ep_k + em_k)``, then min s, then min sum F_in, each over the optimal face
    of the previous objectives (columns with positive reduced cost are frozen at zero)."""
    B = G.shape[0]
    N2 = G.shape[2]
    N = N2 // 2
    m = N + 6 + (1 if has_fmax else 0)
    n = 3 * N + 11 + (1 if has_fmax else 0)
    S = N2
    EP = N2 + 1
    EM = N2 + 4
    TT = N2 + 7
    R = N2 + 8
    SIG = N2 + 11
    PHI = 3 * N + 11
    T = np.zeros((m + 1, n + 1))
    basis = np.zeros(m, np.int64)
    allowed = np.ones(n, np.bool_)
    cost = np.zeros(n)
    for b in range(B):
        T[:, :] = 0.0
        allowed[:] = True
        mub = mu[b]
        for k in range(3):
            for i in range(N):
                gn = G[b, k, 2 * i]
                gt = G[b, k, 2 * i + 1]
                T[k, 2 * i] = gn + mub * gt
                T[k, 2 * i + 1] = gn - mub * gt
            T[k, EP + k] = 1.0
            T[k, EM + k] = -1.0
            T[k, n] = w[b, k]
            T[3 + k, EP + k] = d[b, k]
            T[3 + k, EM + k] = d[b, k]
            T[3 + k, TT] = -1.0
            T[3 + k, R + k] = 1.0
        for i in range(N):
            T[6 + i, 2 * i] = 1.0
            T[6 + i, 2 * i + 1] = 1.0
            T[6 + i, S] = -1.0
            T[6 + i, SIG + i] = 1.0
            basis[6 + i] = SIG + i
        if has_fmax:
            T[6 + N, S] = 1.0
            T[6 + N, PHI] = 1.0
            T[6 + N, n] = fmax[b]
            basis[6 + N] = PHI
        # initial feasible basis: the error variables carry the wrench, t the largest error
        kstar = 0
        emax = -1.0
        for k in range(3):
            if w[b, k] >= 0.0:
                basis[k] = EP + k
            else:
                for j in range(n + 1):
                    T[k, j] = -T[k, j]
                basis[k] = EM + k
            dk = d[b, k]
            for j in range(n + 1):
                T[3 + k, j] -= dk * T[k, j]
            ek = dk * abs(w[b, k])
            if ek > emax:
                emax = ek
                kstar = k
        for k in range(3):
            basis[3 + k] = R + k
        _pivot(T, basis, 3 + kstar, TT)
        st = 0
        for stage in range(4):
            cost[:] = 0.0
            if stage == 0:
                cost[TT] = 1.0
            elif stage == 1:
                for k in range(3):
                    cost[EP + k] = d[b, k]
                    cost[EM + k] = d[b, k]
            elif stage == 2:
                cost[S] = 1.0
            else:
                for j in range(N2):
                    cost[j] = 1.0
            if stage > 0:
                for j in range(n):
                    if T[m, j] > _TOL_D:
                        allowed[j] = False
            _set_objective(T, basis, cost, m, n)
            st = _simplex(T, basis, allowed, m, n)
            if st != 0:
                break
            if stage == 0:  # t* = the optimum of stage 1 (later stages keep it within tol)
                t_out[b] = 0.0
                for i in range(m):
                    if basis[i] == TT and T[i, n] > 0.0:
                        t_out[b] = T[i, n]
        status[b] = st
        for j in range(N2):
            cost[j] = 0.0  # reused as lam
        for i in range(m):
            j = basis[i]
            v = T[i, n]
            if j < N2:
                cost[j] = v if v > 0.0 else 0.0
        for i in range(N):
            forces[b, i, 0] = cost[2 * i] + cost[2 * i + 1]
            forces[b, i, 1] = mub * (cost[2 * i] - cost[2 * i + 1])


def _lam_to_forces(lam: np.ndarray, mu: np.ndarray) -> np.ndarray:
    B = lam.shape[0]
    lp, lm = lam[:, 0::2], lam[:, 1::2]
    forces = np.empty((B, lp.shape[1], 2))
    forces[..., 0] = lp + lm
    forces[..., 1] = mu[:, None] * (lp - lm)
    return forces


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
    Ga, wa, mu, fm, d = _as_batch(G, wrench, mu_f, f_max, torque_len)
    forces, t_star = _minimax_core(Ga, wa, mu, fm, d)
    return _result(Ga, wa, forces, d, t_star)


def _minimax_core(Ga, wa, mu, fm, d):
    """The compiled solve on validated arrays; returns forces (B, N, 2) and t* (B,)."""
    B, _, N2 = Ga.shape
    forces = np.empty((B, N2 // 2, 2))
    t_star = np.empty(B)
    status = np.empty(B, np.int64)
    fm_arr = fm if fm is not None else mu
    _minimax_kernel(Ga, wa, mu, fm_arr, fm is not None, d, forces, t_star, status)
    bad = np.flatnonzero(status != 0)
    if bad.size:  # never seen in testing; keep the answer exact through HiGHS
        for b in bad:
            forces[b], t_star[b] = _linprog_row(
                Ga[b], wa[b], mu[b], None if fm is None else fm[b], d[b]
            )
    return forces, t_star


def _linprog_row(G, w, mu, fmax, d):
    """Slow path for one decision with scipy's HiGHS, the same lexicographic criterion (min
    infinity-norm error t, then 1-norm error, then max normal force s), solved on the wrench
    scaled to unit size (the LP is positively homogeneous in ``(u_bar, f_max)``). Returns
    forces (N, 2) and t*."""
    from scipy.optimize import linprog

    sc = float(max(np.max(np.abs(w) * d), 1e-300))
    w = w / sc
    fmax = None if fmax is None else fmax / sc
    N2 = G.shape[1]
    N = N2 // 2
    # x = lam (2N), s, ep (3), em (3), t
    nv = N2 + 8
    S, EP, EM, TT = N2, N2 + 1, N2 + 4, N2 + 7
    A_eq = np.zeros((3, nv))
    A_eq[:, 0:N2:2] = G[:, 0::2] + mu * G[:, 1::2]
    A_eq[:, 1:N2:2] = G[:, 0::2] - mu * G[:, 1::2]
    A_eq[:, EP:EP + 3] = np.eye(3)
    A_eq[:, EM:EM + 3] = -np.eye(3)
    rows = []
    for i in range(N):
        row = np.zeros(nv)
        row[2 * i] = row[2 * i + 1] = 1.0
        row[S] = -1.0
        rows.append(row)
    for k in range(3):
        row = np.zeros(nv)
        row[EP + k] = row[EM + k] = d[k]
        row[TT] = -1.0
        rows.append(row)
    l1 = np.zeros(nv)
    l1[EP:EP + 3] = d
    l1[EM:EM + 3] = d
    A_ub, b_ub = np.array(rows), np.zeros(len(rows))
    bounds = [(0, None)] * N2 + [(0, fmax)] + [(0, None)] * 7
    opts = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}

    def solve(c, A, b):
        for relax in (1e-12, 1e-9, 1e-6):  # HiGHS may call a bound at the optimum infeasible
            bnd = list(bounds)
            if relax_t[0] is not None:
                bnd[TT] = (0, relax_t[0] + relax)
            bb = b.copy()
            if len(bb) > len(rows):
                bb[-1] += relax
            r = linprog(c, A_ub=A, b_ub=bb, A_eq=A_eq, b_eq=w, bounds=bnd, method="highs",
                        options=opts)
            if r.status == 0:
                return r.x
        raise RuntimeError("coordination fallback LP failed")  # pragma: no cover

    relax_t: list[float | None] = [None]
    c = np.zeros(nv)
    c[TT] = 1.0
    t_star = max(float(solve(c, A_ub, b_ub)[TT]), 0.0)
    relax_t[0] = t_star
    l1_star = float(l1 @ solve(l1, A_ub, b_ub))
    A2, b2 = np.vstack([A_ub, l1]), np.append(b_ub, l1_star)
    c = np.zeros(nv)
    c[S] = 1.0
    x = solve(c, A2, b2)
    lam = np.maximum(x[:N2], 0.0) * sc
    return _lam_to_forces(lam[None], np.array([mu]))[0], t_star * sc


# --------------------------------------------------------------------------------------------
# cvxpy reference


_CVXPY_CACHE: dict[tuple[int, bool], dict[str, Any]] = {}


def _cvxpy_problems(N: int, has_fmax: bool) -> dict[str, Any]:
    """Compile-once cvxpy problems for N fingers (DPP: ``G``, ``u_bar``, ``mu_f``, ``f_max``,
    the error weights and the optimal errors of the earlier fallback stages are
    ``cp.Parameter``)."""
    key = (N, has_fmax)
    if key in _CVXPY_CACHE:
        return _CVXPY_CACHE[key]
    import cvxpy as cp

    Gp = cp.Parameter((3, 2 * N), name="G")
    wp = cp.Parameter(3, name="u_bar")
    mup = cp.Parameter(nonneg=True, name="mu_f")
    dp = cp.Parameter(3, nonneg=True, name="weights")
    tp = cp.Parameter(nonneg=True, name="t_star")
    lp = cp.Parameter(nonneg=True, name="l1_star")
    fmp = cp.Parameter(pos=True, name="f_max") if has_fmax else None

    def cones(x, s):
        fn, ft = x[0::2], x[1::2]
        c = [cp.abs(ft) <= mup * fn, fn >= 0, fn <= s]
        if has_fmax:
            c.append(fn <= fmp)
        return c

    # eq. 37: min max_i F_in
    x1, s1 = cp.Variable(2 * N), cp.Variable()
    p_main = cp.Problem(cp.Minimize(s1), cones(x1, s1) + [Gp @ x1 == wp])
    # fallback: u = G F + e, stage 1 min |d e|_inf, stage 2 min |d e|_1, stage 3 min max F_in
    x2, s2, e2, t2 = cp.Variable(2 * N), cp.Variable(), cp.Variable(3), cp.Variable()
    fit2 = [Gp @ x2 + e2 == wp, cp.abs(cp.multiply(dp, e2)) <= t2]
    p_inf = cp.Problem(cp.Minimize(t2), cones(x2, s2) + fit2)
    x3, s3, e3 = cp.Variable(2 * N), cp.Variable(), cp.Variable(3)
    fit3 = [Gp @ x3 + e3 == wp, cp.abs(cp.multiply(dp, e3)) <= tp]
    l1_3 = cp.sum(cp.abs(cp.multiply(dp, e3)))
    p_l1 = cp.Problem(cp.Minimize(l1_3), cones(x3, s3) + fit3)
    x4, s4, e4 = cp.Variable(2 * N), cp.Variable(), cp.Variable(3)
    a4 = cp.abs(cp.multiply(dp, e4))
    fit4 = [Gp @ x4 + e4 == wp, a4 <= tp, cp.sum(a4) <= lp]
    p_sec = cp.Problem(cp.Minimize(s4), cones(x4, s4) + fit4)
    if not all(p.is_dpp() for p in (p_main, p_inf, p_l1, p_sec)):  # pragma: no cover
        raise RuntimeError("coordination problems must be DPP (compiled once)")
    out = {"G": Gp, "w": wp, "mu": mup, "d": dp, "t": tp, "l1": lp, "fmax": fmp,
           "main": (p_main, x1), "inf": (p_inf, t2), "l1p": (p_l1, l1_3), "sec": (p_sec, x4)}
    _CVXPY_CACHE[key] = out
    return out


_SOLVER: list[str] = []


def _cvxpy_solver() -> str:
    """HiGHS when installed (its one-time banner on stdout is swallowed), else Clarabel."""
    if _SOLVER:
        return _SOLVER[0]
    import cvxpy as cp

    if "HIGHS" not in cp.installed_solvers():
        _SOLVER.append("CLARABEL")
        return _SOLVER[0]
    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()  # prints the banner once per process
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    _SOLVER.append("HIGHS")
    return _SOLVER[0]


def minimax_distribution_cvxpy(
    G: Any, wrench: Any, mu_f: Any, f_max: Any = None, torque_len: Any = None
) -> CoordinationResult:
    """Reference implementation of eq. 37 in cvxpy (same arguments, criterion and result type as
    :func:`minimax_distribution`, without its final sum-of-normal-forces tie-break: where eq. 37
    has several minimisers the forces may differ, ``max_normal``, ``reachable``, ``wrench`` and
    ``residual`` agree). The problems are parameterised (DPP: ``G``, ``u_bar``, ``mu_f``,
    ``f_max`` are ``cp.Parameter``) and compiled once per (N, ``f_max is None``), cached for the
    process; each decision re-solves them (HiGHS when available, else Clarabel). A decision
    that the main problem finds infeasible takes the documented fallback (three more LPs)."""
    import cvxpy as cp

    Ga, wa, mu, fm, d = _as_batch(G, wrench, mu_f, f_max, torque_len)
    B, _, N2 = Ga.shape
    N = N2 // 2
    P = _cvxpy_problems(N, fm is not None)
    solver = _cvxpy_solver()
    forces = np.zeros((B, N, 2))
    t_star = np.zeros(B)
    for b in range(B):
        P["G"].value, P["w"].value, P["mu"].value = Ga[b], wa[b], float(mu[b])
        P["d"].value = d[b]
        if fm is not None:
            P["fmax"].value = float(fm[b])
        prob, x = P["main"]
        prob.solve(solver=solver)
        if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and x.value is not None:
            forces[b] = x.value.reshape(N, 2)
            continue
        prob, t = P["inf"]
        prob.solve(solver=solver)
        t_star[b] = max(float(t.value), 0.0)
        P["t"].value = t_star[b] * (1 + 1e-9) + 1e-12
        prob, l1 = P["l1p"]
        prob.solve(solver=solver)
        P["l1"].value = max(float(l1.value), 0.0) * (1 + 1e-9) + 1e-12
        prob, x = P["sec"]
        prob.solve(solver=solver)
        forces[b] = x.value.reshape(N, 2)
    return _result(Ga, wa, forces, d, t_star)


# --------------------------------------------------------------------------------------------
# minimum sum of squares (ablation: the authors' earlier centralized planner)


@njit(cache=True)
def _gauss_solve(M, r, q):
    """Solve the leading q x q block of M x = r in place (partial pivoting); False if singular
    (a pivot below 1e-13 of the largest diagonal entry)."""
    scale = 0.0
    for c in range(q):
        scale = max(scale, abs(M[c, c]))
    for c in range(q):
        p = c
        big = abs(M[c, c])
        for i in range(c + 1, q):
            if abs(M[i, c]) > big:
                big = abs(M[i, c])
                p = i
        if big <= 1e-13 * scale:
            return False
        if p != c:
            for j in range(q):
                tmp = M[c, j]
                M[c, j] = M[p, j]
                M[p, j] = tmp
            tmp = r[c]
            r[c] = r[p]
            r[p] = tmp
        for i in range(c + 1, q):
            f = M[i, c] / M[c, c]
            if f != 0.0:
                for j in range(c, q):
                    M[i, j] -= f * M[c, j]
                r[i] -= f * r[c]
    for c in range(q - 1, -1, -1):
        acc = r[c]
        for j in range(c + 1, q):
            acc -= M[c, j] * r[j]
        r[c] = acc / M[c, c]
    return True


@njit(cache=True)
def _qp_kernel(G, w, mu, fmax, has_fmax, x0, x_out, status):
    """Primal active-set method for ``min |F|^2`` s.t. ``G F = w`` and per finger
    ``-F_n <= 0``, ``F_t - mu F_n <= 0``, ``-F_t - mu F_n <= 0``, (``F_n <= f_max``), started
    from the feasible minimax forces ``x0`` with an empty working set (Nocedal & Wright 16.3)."""
    B = G.shape[0]
    N2 = G.shape[2]
    N = N2 // 2
    nc = 4 if has_fmax else 3
    M = N * nc
    Aineq = np.zeros((M, N2))
    bineq = np.zeros(M)
    A = np.zeros((3 + N2, N2))
    AAt = np.zeros((3 + N2, 3 + N2))
    rhs = np.zeros(3 + N2)
    x = np.zeros(N2)
    y = np.zeros(N2)
    p = np.zeros(N2)
    work = np.zeros(M, np.bool_)
    wlist = np.zeros(N2, np.int64)
    p_basis = np.zeros((3, N2))
    for b in range(B):
        Aineq[:, :] = 0.0
        bineq[:] = 0.0
        for i in range(N):
            r0 = nc * i
            Aineq[r0, 2 * i] = -1.0
            Aineq[r0 + 1, 2 * i] = -mu[b]
            Aineq[r0 + 1, 2 * i + 1] = 1.0
            Aineq[r0 + 2, 2 * i] = -mu[b]
            Aineq[r0 + 2, 2 * i + 1] = -1.0
            if has_fmax:
                Aineq[r0 + 3, 2 * i] = 1.0
                bineq[r0 + 3] = fmax[b]
        for j in range(N2):
            x[j] = x0[b, j]
        # independent rows of G (Gram-Schmidt); x0 satisfies all three, so the rest follow
        neq = 0
        for k in range(3):
            nrm = 0.0
            for j in range(N2):
                y[j] = G[b, k, j]
                nrm += y[j] * y[j]
            for r in range(neq):
                dot = 0.0
                for j in range(N2):
                    dot += p_basis[r, j] * y[j]
                for j in range(N2):
                    y[j] -= dot * p_basis[r, j]
            res = 0.0
            for j in range(N2):
                res += y[j] * y[j]
            if res > 1e-20 * nrm and res > 0.0:
                inv = 1.0 / math.sqrt(res)
                for j in range(N2):
                    p_basis[neq, j] = y[j] * inv
                neq += 1
        work[:] = False
        nw = 0
        st = 1
        full_step = False
        for _ in range(200):
            q = neq + nw
            for k in range(neq):
                for j in range(N2):
                    A[k, j] = p_basis[k, j]
            for k in range(nw):
                for j in range(N2):
                    A[neq + k, j] = Aineq[wlist[k], j]
            for k1 in range(q):
                acc = 0.0
                for j in range(N2):
                    acc += A[k1, j] * x[j]
                rhs[k1] = acc
                for k2 in range(q):
                    acc = 0.0
                    for j in range(N2):
                        acc += A[k1, j] * A[k2, j]
                    AAt[k1, k2] = acc
            if not _gauss_solve(AAt, rhs, q):
                st = 2
                break
            # y = A^T kappa: the least-norm point with the working constraints at x's values
            pn = 0.0
            xn = 0.0
            for j in range(N2):
                acc = 0.0
                for k in range(q):
                    acc += A[k, j] * rhs[k]
                y[j] = acc
                p[j] = acc - x[j]
                pn = max(pn, abs(p[j]))
                xn = max(xn, abs(x[j]))
            # stationary after a full step (then p = 0 in exact arithmetic) or a tiny one
            if full_step or pn <= 1e-9 * xn:
                # multipliers lambda = -2 kappa must be >= 0 on the working inequalities
                worst = -1
                wv = 1e-10 * xn
                for k in range(nw):
                    if rhs[neq + k] > wv:
                        wv = rhs[neq + k]
                        worst = k
                if worst < 0:
                    for j in range(N2):
                        x[j] = y[j]
                    st = 0
                    break
                work[wlist[worst]] = False
                for k in range(worst, nw - 1):
                    wlist[k] = wlist[k + 1]
                nw -= 1
                full_step = False
                continue
            alpha = 1.0
            block = -1
            for c in range(M):
                if not work[c]:
                    ap = 0.0
                    ax = 0.0
                    for j in range(N2):
                        ap += Aineq[c, j] * p[j]
                        ax += Aineq[c, j] * x[j]
                    if ap > 1e-10 * pn * (1.0 + mu[b]):  # else a^T p = 0: dependent on W
                        slack = bineq[c] - ax
                        if slack < 0.0:
                            slack = 0.0
                        a = slack / ap
                        if a < alpha:
                            alpha = a
                            block = c
            for j in range(N2):
                x[j] += alpha * p[j]
            full_step = block < 0
            if full_step:
                for j in range(N2):
                    x[j] = y[j]
            if block >= 0:
                if neq + nw >= N2:
                    st = 3
                    break
                work[block] = True
                wlist[nw] = block
                nw += 1
        status[b] = st
        for j in range(N2):
            x_out[b, j] = x[j]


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
    Ga, wa, mu, fm, d = _as_batch(G, wrench, mu_f, f_max, torque_len)
    f0, t0 = _minimax_core(Ga, wa, mu, fm, d)
    mm = _result(Ga, wa, f0, d, t0)
    B, _, N2 = Ga.shape
    target = np.ascontiguousarray(mm.wrench)
    x0 = np.ascontiguousarray(mm.forces.reshape(B, N2))
    x = np.empty((B, N2))
    status = np.empty(B, np.int64)
    fm_arr = fm if fm is not None else np.zeros(B)
    _qp_kernel(Ga, target, mu, fm_arr, fm is not None, x0, x, status)
    bad = status != 0
    x[bad] = x0[bad]  # rank-deficient working set: keep the (feasible) minimax forces
    forces = x.reshape(B, N2 // 2, 2).copy()
    forces[..., 0] = np.maximum(forces[..., 0], 0.0)
    t_star = np.where(mm.reachable, 0.0, mm.residual)
    return _result(Ga, wa, forces, d, t_star)


# --------------------------------------------------------------------------------------------
# benchmark


def _paper_problem(n: int, seed: int, contacts: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Grasp on the paper's triangle (default: the paper's contacts, eq. 38-42, read
    geometry-consistently), random orientations and wrenches."""
    import coop_env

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
