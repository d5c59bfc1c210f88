"""Force coordination (paper eq. 36-37): the fast solver against HiGHS (scipy.optimize.linprog)
on 10k random reachable wrenches, against cvxpy on a few hundred, the documented fallback for
unreachable wrenches, two- and four-finger grasps, the least-squares ablation, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

import coop_env
from baselines.coordination import (
    CoordinationResult,
    minimax_distribution,
    minimax_distribution_cvxpy,
    qp_distribution,
    torque_length,
    wrench_error,
)
from train.bench.coordination import benchmark

HIGHS_OPTS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
BODY = coop_env.paper_triangle()
PAPER = coop_env.make_grasp(BODY)
TWO = coop_env.make_grasp(
    BODY, [{"edge": 0, "s": 0.4}, {"edge": 1, "s": 0.5}], 0.8, require_force_closure=False
)
FOUR = coop_env.make_grasp(
    BODY,
    [{"edge": 0, "s": 0.3}, {"edge": 0, "s": 0.7}, {"edge": 1, "s": 0.5}, {"edge": 2, "s": 0.4}],
    0.8,
)


def random_grasp(rng: np.random.Generator, n: int, mu_f: float) -> coop_env.Grasp:
    while True:
        contacts = [{"edge": int(rng.integers(3)), "s": float(rng.uniform(0.1, 0.9))}
                    for _ in range(n)]
        try:
            return coop_env.make_grasp(BODY, contacts, mu_f)
        except ValueError:
            continue


# ---------------------------------------------------------------------------------------------
# independent references, written on the forces (F_n, F_t) directly (not the cone-edge form)


def _blocks(G, mu, fmax):
    """Per decision: equality block (3, 2N+1) on x = (F, s) and inequality block."""
    N2 = G.shape[1]
    N = N2 // 2
    A_eq = np.hstack([G, np.zeros((3, 1))])
    rows = []
    for i in range(N):
        for sgn in (1.0, -1.0):  # +-F_t - mu F_n <= 0
            r = np.zeros(N2 + 1)
            r[2 * i + 1], r[2 * i] = sgn, -mu
            rows.append(r)
        r = np.zeros(N2 + 1)  # F_n - s <= 0
        r[2 * i], r[N2] = 1.0, -1.0
        rows.append(r)
    bounds = []
    for _ in range(N):
        bounds += [(0, fmax), (None, None)]
    return A_eq, np.array(rows), bounds + [(0, None)]


def linprog_minimax(G, w, mu, fmax=None, chunk=200):
    """eq. 37 with HiGHS, many decisions per call as one block-diagonal LP (the sum of the
    independent objectives). Returns s* (B,) and NaN where infeasible."""
    B = len(G)
    out = np.full(B, np.nan)
    mu = np.broadcast_to(mu, (B,))
    for lo in range(0, B, chunk):
        idx = range(lo, min(B, lo + chunk))
        eqs, ubs, bnds, c = [], [], [], []
        for b in idx:
            A_eq, A_ub, bounds = _blocks(G[b], mu[b], fmax)
            eqs.append(A_eq)
            ubs.append(A_ub)
            bnds += bounds
            cb = np.zeros(A_eq.shape[1])
            cb[-1] = 1.0
            c.append(cb)
        res = linprog(np.concatenate(c), A_ub=sp.block_diag(ubs, "csr"),
                      b_ub=np.zeros(sum(u.shape[0] for u in ubs)),
                      A_eq=sp.block_diag(eqs, "csr"), b_eq=np.concatenate([w[b] for b in idx]),
                      bounds=bnds, method="highs", options=HIGHS_OPTS)
        if res.status == 0:
            nv = G.shape[2] + 1
            out[lo:lo + len(idx)] = res.x[nv - 1::nv]
        elif len(idx) > 1:  # some decision infeasible: one at a time
            for b in idx:
                out[b] = linprog_minimax(G[b:b + 1], w[b:b + 1], mu[b:b + 1], fmax)[0]
    return out


def linprog_fallback(G, w, mu, fmax, length):
    """The documented fallback for one decision (HiGHS): min t = |e|_inf,w, then min |e|_1,w
    with |e|_inf,w <= t*, then min s = max F_in with both at their optima; e = u_bar - G F,
    weights (1, 1, 1/length). Returns (t*, l1*, s*)."""
    A_eq, A_ub, bounds = _blocks(G, mu, fmax)
    nx = A_eq.shape[1]  # x = (F, s, e (3), a (3) >= |d e|, t)
    T = nx + 6
    A_eq = np.hstack([A_eq, np.eye(3), np.zeros((3, 4))])
    A_ub = np.hstack([A_ub, np.zeros((len(A_ub), 7))])
    extra = []
    for k, dk in enumerate((1.0, 1.0, 1.0 / length)):
        for sgn in (1.0, -1.0):  # +-d_k e_k <= a_k
            r = np.zeros(nx + 7)
            r[nx + k], r[nx + 3 + k] = sgn * dk, -1.0
            extra.append(r)
        r = np.zeros(nx + 7)  # a_k <= t
        r[nx + 3 + k], r[T] = 1.0, -1.0
        extra.append(r)
    A_ub = np.vstack([A_ub, extra])
    bounds = bounds + [(None, None)] * 3 + [(0, None)] * 4

    def solve(c, A, b_ub):
        r = linprog(c, A_ub=A, b_ub=b_ub, A_eq=A_eq, b_eq=w, bounds=bounds, method="highs",
                    options=HIGHS_OPTS)
        assert r.status == 0
        return r.x

    c_t = np.zeros(nx + 7)
    c_t[T] = 1.0
    t_star = solve(c_t, A_ub, np.zeros(len(A_ub)))[T]
    bounds[T] = (0, t_star + 1e-12)
    c_l1 = np.zeros(nx + 7)
    c_l1[nx + 3:nx + 6] = 1.0
    l1_star = c_l1 @ solve(c_l1, A_ub, np.zeros(len(A_ub)))
    A2 = np.vstack([A_ub, c_l1])
    b2 = np.append(np.zeros(len(A_ub)), l1_star + 1e-12)
    c_s = np.zeros(nx + 7)
    c_s[nx - 1] = 1.0
    s_star = solve(c_s, A2, b2)[nx - 1]
    return t_star, l1_star, s_star


def l1_error(res, w, length):
    e = np.abs(w - res.wrench)
    return e[:, 0] + e[:, 1] + e[:, 2] / length


def check_constraints(res: CoordinationResult, G, w, mu, fmax=None, tol=1e-8):
    Fn, Ft = res.forces[..., 0], res.forces[..., 1]
    mu = np.broadcast_to(np.asarray(mu, float), (len(Fn),))[:, None]
    assert np.all(Fn >= -tol), "push only"
    assert np.all(np.abs(Ft) <= mu * Fn + tol), "friction cone"
    if fmax is not None:
        assert np.all(Fn <= fmax + tol), "F_max"
    achieved = np.einsum("bkj,bj->bk", G, res.forces.reshape(len(Fn), -1))
    np.testing.assert_allclose(res.wrench, achieved, rtol=0, atol=tol)
    r = res.reachable
    np.testing.assert_allclose(achieved[r], w[r], rtol=0, atol=tol)
    np.testing.assert_allclose(res.max_normal, Fn.max(axis=1), rtol=0, atol=1e-12)


def random_batch(rng, grasp, B, force=10.0, torque=0.5):
    theta = rng.uniform(-np.pi, np.pi, B)
    G = coop_env.grasp_matrix(grasp.W, theta)
    w = rng.normal(size=(B, 3)) * np.array([force, force, torque])
    return G, w


# ---------------------------------------------------------------------------------------------


def test_matches_linprog_on_10k_reachable_wrenches():
    """10k reachable decisions: paper grasp, random force-closure 3- and 4-finger grasps, random
    orientation, per-row mu_f; half of them with an F_max that is not binding."""
    rng = np.random.default_rng(0)
    Gs, ws, mus = [], [], []
    for k in range(20):
        grasp = PAPER if k == 0 else random_grasp(rng, 3 if k % 2 else 4, 0.8)
        G, w = random_batch(rng, grasp, 500)
        Gs.append(G)
        ws.append(w)
        mus.append(rng.uniform(0.8, 1.2, 500))  # >= 0.8 keeps the grasp force-closure
    total = 0
    for k in range(20):
        G, w, mu = Gs[k], ws[k], mus[k]
        fmax = None if k % 2 == 0 else 1e4
        res = minimax_distribution(G, w, mu, fmax)
        ref = linprog_minimax(G, w, mu, fmax)
        assert np.all(np.isfinite(ref)) and res.reachable.all()
        np.testing.assert_allclose(res.max_normal, ref, rtol=0, atol=1e-6 * max(1, ref.max()))
        check_constraints(res, G, w, mu, fmax)
        assert np.all(res.residual <= 1e-9)
        total += len(w)
    assert total >= 10_000


def test_matches_cvxpy_on_a_subset():
    """cvxpy (HiGHS through cvxpy) on 300 decisions (slow: about 2 ms each), with and without a
    binding F_max, three and four fingers."""
    rng = np.random.default_rng(1)
    for grasp, fmax in ((PAPER, None), (PAPER, 30.0), (FOUR, 20.0)):
        G, w = random_batch(rng, grasp, 100)
        res = minimax_distribution(G, w, 0.8, fmax)
        ref = minimax_distribution_cvxpy(G, w, 0.8, fmax)
        np.testing.assert_array_equal(res.reachable, ref.reachable)
        np.testing.assert_allclose(res.max_normal, ref.max_normal, atol=1e-6)
        np.testing.assert_allclose(res.residual, ref.residual, atol=1e-6)
        length = torque_length(G)
        np.testing.assert_allclose(l1_error(res, w, length), l1_error(ref, w, length), atol=1e-6)
        check_constraints(ref, G, w, 0.8, fmax, tol=1e-6)
        if fmax is not None:
            assert not res.reachable.all()


def test_cvxpy_problem_is_compiled_once():
    from baselines import coordination

    G, w = random_batch(np.random.default_rng(8), PAPER, 4)
    minimax_distribution_cvxpy(G[:2], w[:2], 0.8, 30.0)
    problems = coordination._cvxpy_problems(3, True)
    prog = problems["main"][0]._cache.param_prog  # cvxpy's compiled parametric program
    assert prog is not None and problems["main"][0].is_dpp()
    minimax_distribution_cvxpy(G[2:], w[2:], 0.8, 30.0)
    assert coordination._cvxpy_problems(3, True) is problems
    assert problems["main"][0]._cache.param_prog is prog


def test_unreachable_fmax_takes_documented_fallback():
    rng = np.random.default_rng(2)
    G, w = random_batch(rng, PAPER, 400, force=30.0, torque=1.5)
    fmax = 25.0
    res = minimax_distribution(G, w, 0.8, fmax)
    s_free = linprog_minimax(G, w, 0.8, None)
    np.testing.assert_array_equal(res.reachable, s_free <= fmax + 1e-9)
    bad = np.flatnonzero(~res.reachable)
    assert 50 < bad.size < 400
    check_constraints(res, G, w, 0.8, fmax)
    length = torque_length(G)
    l1 = l1_error(res, w, length)
    for b in bad[:60]:
        t_ref, l1_ref, s_ref = linprog_fallback(G[b], w[b], 0.8, fmax, length[b])
        assert t_ref > 1e-6
        assert res.residual[b] == pytest.approx(t_ref, abs=1e-6)
        assert l1[b] == pytest.approx(l1_ref, abs=1e-6)
        assert res.max_normal[b] == pytest.approx(s_ref, abs=1e-6)
    # the fallback wrench is no farther than the naive one (scaling u_bar into reach)
    scaled = minimax_distribution(G[bad], w[bad] * (fmax / s_free[bad])[:, None], 0.8, fmax)
    assert scaled.reachable.all()
    e_scaled = wrench_error(w[bad], scaled.wrench, length[bad])
    assert np.all(res.residual[bad] <= e_scaled + 1e-9)


def test_fallback_keeps_the_components_it_can_meet():
    """Two frictionless fingers whose normal lines pass through the centroid (the paper's
    fingers 1 and 2) produce no torque: a wrench with a reachable force and a torque misses the
    torque, and stage 2 of the criterion (least 1-norm error) still meets the force exactly
    instead of giving it away up to the infinity-norm error."""
    grasp = coop_env.make_grasp(BODY, coop_env.paper_contacts()[:2], 0.0,
                                require_force_closure=False)
    np.testing.assert_allclose(grasp.W[2, 0::2], 0.0, atol=1e-12)  # normals: no torque
    n1, n2 = grasp.normals
    force = 3.0 * n1 + 5.0 * n2
    w = np.array([[force[0], force[1], 2.0]])
    res = minimax_distribution(grasp.W, w, 0.0)
    assert not res.reachable[0]
    length = torque_length(grasp.W)[0]
    assert res.residual[0] == pytest.approx(2.0 / length)
    np.testing.assert_allclose(res.wrench[0], [force[0], force[1], 0.0], atol=1e-9)
    np.testing.assert_allclose(res.forces[0], [[3.0, 0.0], [5.0, 0.0]], atol=1e-9)
    t_ref, l1_ref, s_ref = linprog_fallback(grasp.W, w[0], 0.0, None, length)
    assert (t_ref, l1_ref, s_ref) == pytest.approx((2.0 / length, 2.0 / length, 5.0), abs=1e-6)


def test_two_finger_grasp_not_force_closure():
    """Two fingers cannot produce every wrench: reachable decisions match linprog's
    feasibility and optimum, the others take the fallback (checked against linprog)."""
    assert not coop_env.is_force_closure(TWO.W, 0.8)
    rng = np.random.default_rng(3)
    G, w = random_batch(rng, TWO, 300)
    res = minimax_distribution(G, w, 0.8)
    ref = np.array([linprog_minimax(G[b:b + 1], w[b:b + 1], 0.8)[0] for b in range(len(w))])
    feasible = np.isfinite(ref)
    assert 0 < feasible.sum() < len(w)
    np.testing.assert_array_equal(res.reachable, feasible)
    np.testing.assert_allclose(res.max_normal[feasible], ref[feasible], atol=1e-6)
    check_constraints(res, G, w, 0.8)
    length = torque_length(G)
    l1 = l1_error(res, w, length)
    for b in np.flatnonzero(~feasible)[:40]:
        t_ref, l1_ref, s_ref = linprog_fallback(G[b], w[b], 0.8, None, length[b])
        assert res.residual[b] == pytest.approx(t_ref, abs=1e-6)
        assert l1[b] == pytest.approx(l1_ref, abs=1e-6)
        assert res.max_normal[b] == pytest.approx(s_ref, abs=1e-6)


def test_four_fingers_and_rotation_invariance():
    """G = R(theta) W: solving in the world frame equals solving in the body frame."""
    rng = np.random.default_rng(4)
    theta = rng.uniform(-np.pi, np.pi, 500)
    w_body = rng.normal(size=(500, 3)) * np.array([10.0, 10.0, 0.5])
    c, s = np.cos(theta), np.sin(theta)
    w_world = np.stack([c * w_body[:, 0] - s * w_body[:, 1],
                        s * w_body[:, 0] + c * w_body[:, 1], w_body[:, 2]], axis=1)
    a = minimax_distribution(coop_env.grasp_matrix(FOUR.W, theta), w_world, 0.8)
    b = minimax_distribution(FOUR.W, w_body, 0.8)  # one (3, 2N) matrix broadcast over B
    assert a.forces.shape == (500, 4, 2) and a.reachable.all()
    np.testing.assert_allclose(a.max_normal, b.max_normal, atol=1e-9)


def test_scaling_and_finger_order_invariance():
    """eq. 37 is positively homogeneous in (u_bar, F_max), and the optimum does not depend on
    the order of the fingers."""
    rng = np.random.default_rng(7)
    G, w = random_batch(rng, FOUR, 300, force=20.0, torque=1.0)
    base = minimax_distribution(G, w, 0.8, 20.0)
    big = minimax_distribution(G, 1e3 * w, 0.8, 2e4)
    np.testing.assert_allclose(big.max_normal, 1e3 * base.max_normal, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(big.reachable, base.reachable)
    perm = np.array([2, 0, 3, 1])
    cols = np.stack([2 * perm, 2 * perm + 1], axis=1).ravel()
    shuffled = minimax_distribution(G[:, :, cols], w, 0.8, 20.0)
    np.testing.assert_allclose(shuffled.max_normal, base.max_normal, atol=1e-9)
    np.testing.assert_allclose(shuffled.residual, base.residual, atol=1e-9)


def test_zero_wrench_gives_zero_forces():
    for grasp in (PAPER, TWO, FOUR):
        res = minimax_distribution(grasp.W, np.zeros(3), 0.8, 30.0)
        assert res.reachable.all()
        np.testing.assert_array_equal(res.forces, 0.0)
        assert res.max_normal[0] == 0.0
        q = qp_distribution(grasp.W, np.zeros((2, 3)), 0.8)
        np.testing.assert_allclose(q.forces, 0.0, atol=1e-12)


def test_frictionless_fingers():
    rng = np.random.default_rng(5)
    G, w = random_batch(rng, FOUR, 100)
    res = minimax_distribution(G, w, 0.0)
    ref = np.array([linprog_minimax(G[b:b + 1], w[b:b + 1], 0.0)[0] for b in range(100)])
    np.testing.assert_array_equal(res.reachable, np.isfinite(ref))
    np.testing.assert_allclose(res.max_normal[res.reachable], ref[res.reachable], atol=1e-6)
    np.testing.assert_array_equal(res.forces[..., 1], 0.0)


@pytest.mark.parametrize("grasp, fmax", [(PAPER, 30.0), (TWO, None), (FOUR, 15.0)])
def test_qp_distribution_minimises_sum_of_squares(grasp, fmax):
    """The least-squares ablation against cvxpy (Clarabel, tight tolerances) on 50 decisions;
    unreachable ones use the same fallback wrench as the minimax solver."""
    import cvxpy as cp

    rng = np.random.default_rng(6)
    G, w = random_batch(rng, grasp, 150, force=20.0, torque=1.0)
    q = qp_distribution(G, w, 0.8, fmax)
    m = minimax_distribution(G, w, 0.8, fmax)
    check_constraints(q, G, w, 0.8, fmax)
    np.testing.assert_array_equal(q.reachable, m.reachable)
    np.testing.assert_allclose(q.wrench, m.wrench, atol=1e-8)  # same fallback wrench
    n2 = G.shape[2]
    x = cp.Variable(n2)
    Gp, wp = cp.Parameter((3, n2)), cp.Parameter(3)
    cons = [Gp @ x == wp, cp.abs(x[1::2]) <= 0.8 * x[0::2]]
    if fmax is not None:
        cons.append(x[0::2] <= fmax)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x)), cons)
    for b in range(0, 150, 3):
        Gp.value, wp.value = G[b], q.wrench[b]
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        assert np.sum(q.forces[b] ** 2) == pytest.approx(prob.value, rel=1e-7, abs=1e-9)
    assert np.all(np.sum(q.forces**2, axis=(1, 2)) <= np.sum(m.forces**2, axis=(1, 2)) + 1e-9)
    assert np.all(q.max_normal >= m.max_normal - 1e-9)
    if grasp.n_fingers > 2:  # (two fingers: a one-parameter family, often the same maximum)
        assert np.any(q.max_normal > m.max_normal + 1e-3)  # the criteria differ


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"G": np.zeros((4, 3, 5))}, "G"),
        ({"G": np.zeros((4, 2, 6))}, "G"),
        ({"G": "abc"}, "G"),
        ({"wrench": np.zeros((4, 2))}, "wrench"),
        ({"wrench": np.full((4, 3), np.nan)}, "wrench"),
        ({"wrench": np.zeros((5, 3))}, "wrench"),
        ({"mu_f": -0.1}, "mu_f"),
        ({"mu_f": np.array([0.5, np.nan, 0.5, 0.5])}, "mu_f"),
        ({"mu_f": np.ones(3)}, "mu_f"),
        ({"f_max": 0.0}, "f_max"),
        ({"f_max": -5.0}, "f_max"),
    ],
)
@pytest.mark.parametrize("fn", [minimax_distribution, qp_distribution,
                                minimax_distribution_cvxpy])
def test_bad_input_raises(kwargs, name, fn):
    args = {"G": coop_env.grasp_matrix(PAPER.W, np.zeros(4)), "wrench": np.ones((4, 3)),
            "mu_f": 0.8, "f_max": None}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        fn(**args)


def test_benchmark_reports_rates():
    out = benchmark(n=512, n_single=50, n_cvxpy=20)
    for key in ("fast_batched_per_s", "fast_single_per_s", "cvxpy_per_s"):
        assert out[key] > 0
    assert out["ratio_batched_vs_cvxpy"] == pytest.approx(
        out["fast_batched_per_s"] / out["cvxpy_per_s"])
    assert out["max_abs_objective_diff_vs_cvxpy"] < 1e-6


def test_threaded_minimax_matches_the_serial_kernel_bit_for_bit() -> None:
    """Batches from PARALLEL_MIN_DECISIONS on are solved in slices on numba's threads; the answers
    are those of the serial kernel, bit for bit (with and without f_max, per-row mu_f)."""
    import numpy as np

    import coop_env
    from baselines.coordination.problem import as_batch
    from baselines.coordination.simplex import PARALLEL_MIN_DECISIONS, minimax_kernel, minimax_kernel_parallel

    grasp = coop_env.make_grasp(coop_env.paper_triangle(), None, require_force_closure=False)
    rng = np.random.default_rng(3)
    n = PARALLEL_MIN_DECISIONS + 37
    G = coop_env.grasp_matrix(grasp.W, rng.uniform(-np.pi, np.pi, n))
    w = rng.normal(size=(n, 3)) * np.array([10.0, 10.0, 0.5])
    for f_max in (None, 30.0):
        Ga, wa, mu, fm, d = as_batch(G, w, rng.uniform(0.3, 1.0, n), f_max, None)
        outs = []
        for kernel, extra in ((minimax_kernel, ()), (minimax_kernel_parallel, (7,))):
            f, t, s = np.empty((n, 3, 2)), np.empty(n), np.empty(n, np.int64)
            kernel(Ga, wa, mu, mu if fm is None else fm, fm is not None, d, f, t, s, *extra)
            outs.append((f, t, s))
        for a, b in zip(*outs):
            np.testing.assert_array_equal(a, b)
