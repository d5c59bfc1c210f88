"""Reference solvers of eq. 37: the HiGHS slow path and the cvxpy formulation.

- :func:`linprog_row`: one decision with scipy's HiGHS under the same lexicographic criterion as
  the compiled simplex; :func:`baselines.coordination.minimax_distribution` falls back to it for a
  decision whose simplex does not finish (never observed in testing).
- :func:`minimax_distribution_cvxpy`: eq. 37 written directly in cvxpy (parameterised, DPP,
  compiled once per finger count and ``f_max is None``), the independent reference of the tests
  and of the benchmark.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np

from coop_env.layout import cone_edges, edge_weights_to_force

from .problem import CoordinationResult, as_batch, make_result


def linprog_row(G, w, mu, fmax, d):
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
    A_eq[:, :N2] = cone_edges(G, mu)  # columns W_in + mu W_it, W_in - mu W_it per finger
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
    fn, ft = edge_weights_to_force(lam[0::2], lam[1::2], mu)
    return np.stack([fn, ft], axis=-1), t_star * sc


# --------------------------------------------------------------------------------------------
# cvxpy reference


_CVXPY_CACHE: dict[tuple[int, bool], dict[str, Any]] = {}


def cvxpy_problems(N: int, has_fmax: bool) -> dict[str, Any]:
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

    Ga, wa, mu, fm, d = as_batch(G, wrench, mu_f, f_max, torque_len)
    B, _, N2 = Ga.shape
    N = N2 // 2
    P = cvxpy_problems(N, fm is not None)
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
    return make_result(Ga, wa, forces, d, t_star)
