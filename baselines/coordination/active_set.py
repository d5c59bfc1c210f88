"""The compiled primal active-set method behind :func:`baselines.coordination.qp_distribution`.

The ablation of the authors' earlier centralized planner: minimum sum of squared finger forces
``min |F|^2`` under the constraints of eq. 37, solved exactly on ``F`` itself (Nocedal and Wright,
Alg. 16.3) from the feasible minimax forces. :func:`qp_kernel_parallel` solves large batches in
slices on numba's threads (from ``simplex.PARALLEL_MIN_DECISIONS`` decisions on).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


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
def qp_kernel(G, w, mu, fmax, has_fmax, x0, x_out, status):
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


@njit(cache=True, parallel=True)
def qp_kernel_parallel(G, w, mu, fmax, has_fmax, x0, x_out, status, chunks):
    """:func:`qp_kernel` threaded: the decisions in ``chunks`` contiguous slices solved side by side
    (the same per-decision arithmetic, so the same answers bit for bit)."""
    B = G.shape[0]
    for c in prange(chunks):
        lo = c * B // chunks
        hi = (c + 1) * B // chunks
        qp_kernel(G[lo:hi], w[lo:hi], mu[lo:hi], fmax[lo:hi], has_fmax, x0[lo:hi], x_out[lo:hi], status[lo:hi])
