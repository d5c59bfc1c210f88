"""The compiled dense simplex behind :func:`baselines.coordination.minimax_distribution` (eq. 37).

Each finger force is a nonnegative combination of its two friction-cone edges,
``(F_in, F_it) = lam_i+ (1, mu_f) + lam_i- (1, -mu_f)``, so eq. 37 becomes a small LP in
``lam >= 0`` and the slack ``s = max_i F_in``. :func:`minimax_kernel` builds that LP per decision
from a basis that is feasible by construction (no phase 1) and solves four objectives
lexicographically (weighted infinity-norm wrench error, weighted 1-norm error, ``max_i F_in``,
``sum_i F_in``); :func:`_simplex` is Dantzig pricing with Bland's rule after 50 pivots.
:func:`minimax_kernel_parallel` solves large batches in slices on numba's threads. The cone
edges and the force read-out are the compiled helpers of :mod:`coop_env.layout` (one formula for
the environment and the solver).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from coop_env.layout import cone_edge_pair, edge_weights_to_force

_TOL_D = 1e-10  # reduced-cost tolerance of the simplex
_TOL_P = 1e-10  # smallest pivot element
_MAX_ITER = 500
#: batches from this size on are solved by :func:`minimax_kernel_parallel` (~2 us per decision, so
#: the ~0.1 ms start of the thread pool is amortised)
PARALLEL_MIN_DECISIONS = 256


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
def minimax_kernel(G, w, mu, fmax, has_fmax, d, forces, t_out, status):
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
                T[k, 2 * i], T[k, 2 * i + 1] = cone_edge_pair(G[b, k, 2 * i], G[b, k, 2 * i + 1], mub)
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
            forces[b, i, 0], forces[b, i, 1] = edge_weights_to_force(cost[2 * i], cost[2 * i + 1], mub)


@njit(cache=True, parallel=True)
def minimax_kernel_parallel(G, w, mu, fmax, has_fmax, d, forces, t_out, status, chunks):
    """:func:`minimax_kernel` threaded: the decisions in ``chunks`` contiguous slices solved side by
    side (the same per-decision arithmetic, so the same answers bit for bit)."""
    B = G.shape[0]
    for c in prange(chunks):
        lo = c * B // chunks
        hi = (c + 1) * B // chunks
        minimax_kernel(G[lo:hi], w[lo:hi], mu[lo:hi], fmax[lo:hi], has_fmax, d[lo:hi], forces[lo:hi],
                       t_out[lo:hi], status[lo:hi])
