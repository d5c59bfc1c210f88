"""H-infinity design, neural approximator and sampled-data limits (paper Section III-A, eq. 5-35;
errata 3-8 of docs/design.md)."""

import numpy as np
import pytest
import scipy.linalg as sla

from baselines.hinf import (
    PAPER_EIGENVALUES,
    PAPER_K1,
    PAPER_K2,
    PAPER_P,
    PAPER_Q,
    PAPER_RHOS,
    NeuralApproximator,
    NNHinfController,
    error_dynamics,
    hinf_design,
    solve_riccati_like,
)
from baselines.sampled import (
    check_sampling,
    gain_margin,
    is_sampled_stable,
    max_stable_period,
    min_stable_rho,
    sampled_closed_loop,
)


@pytest.mark.parametrize("rho", PAPER_RHOS)
def test_P_equals_printed_to_4_decimals(rho):
    d = hinf_design(rho)
    np.testing.assert_allclose(d.P, PAPER_P, atol=5e-5, rtol=0)
    # erratum 7: with R = rho^2 I eq. 30 is the Lyapunov equation
    np.testing.assert_allclose(d.P @ d.A + d.A.T @ d.P + d.Q, 0, atol=1e-9)


def test_A_B_structure_K1_on_position():
    A, B = error_dynamics(PAPER_K1, PAPER_K2)
    np.testing.assert_array_equal(A[:3, 3:], np.eye(3))
    np.testing.assert_array_equal(A[3:, :3], -PAPER_K1)  # erratum 5
    np.testing.assert_array_equal(A[3:, 3:], -PAPER_K2)
    np.testing.assert_array_equal(B, np.vstack([np.zeros((3, 3)), np.eye(3)]))
    with pytest.raises(ValueError, match="Hurwitz"):
        error_dynamics(-PAPER_K1, PAPER_K2)


def test_nominal_eigenvalues_match_printed_except_misprinted_pair():
    ev = hinf_design(0.3).nominal_eigenvalues
    for z in PAPER_EIGENVALUES:
        dist = np.min(np.abs(ev - z))
        if abs(z.imag) > 0:  # erratum 6: printed -2.5 +- 2.7839i
            assert dist > 1.0
        else:
            assert dist < 1e-4, z
    np.testing.assert_allclose(np.sort_complex(ev[np.abs(ev.imag) > 0]),
                               [-2.5 - 1.3228757j, -2.5 + 1.3228757j], atol=1e-6)


def test_closed_loop_fast_pole_follows_erratum_8():
    # pole near -(P22/rho^2 + k2) on the theta axis: ~ -130, -1130, -4500 1/s
    for rho, pole in zip(PAPER_RHOS, (-130.0, -1130.0, -4505.0)):
        ev = hinf_design(rho).closed_loop_eigenvalues
        assert np.max(ev.real) < 0
        assert abs(ev.real.min() - pole) / abs(pole) < 0.01


def test_general_riccati_with_R_below_rho2():
    rho = 0.3
    A, B = error_dynamics()
    R = np.diag([0.5, 0.8, 1.0]) * rho**2
    P = solve_riccati_like(A, B, PAPER_Q, R, rho)
    S = np.linalg.inv(R) - np.eye(3) / rho**2
    res = P @ A + A.T @ P + PAPER_Q - P @ B @ S @ B.T @ P
    assert np.abs(res).max() < 1e-6 * np.abs(P).max()
    assert np.linalg.eigvalsh(P).min() > 0
    assert np.abs(P - PAPER_P).max() > 1.0  # differs from the Lyapunov solution
    # R = 0.5 rho^2 I on every axis equals the standard ARE with R_eff = S^-1
    R2 = 0.5 * rho**2 * np.eye(3)
    S2 = np.linalg.inv(R2) - np.eye(3) / rho**2
    ref = sla.solve_continuous_are(A, B, PAPER_Q, np.linalg.inv(S2))
    np.testing.assert_allclose(solve_riccati_like(A, B, PAPER_Q, R2, rho), ref, rtol=1e-8)


def test_riccati_refuses_bad_weights():
    A, B = error_dynamics()
    with pytest.raises(ValueError, match="R <= rho"):
        solve_riccati_like(A, B, PAPER_Q, 0.2 * np.eye(3), 0.3)  # R > rho^2 I
    with pytest.raises(ValueError, match="positive definite"):
        solve_riccati_like(A, B, PAPER_Q, -np.eye(3), 0.3)
    with pytest.raises(ValueError, match="positive-definite"):
        solve_riccati_like(A, B, np.zeros((6, 6)), 0.09 * np.eye(3), 0.3)  # Q = 0: P = 0
    with pytest.raises(ValueError, match="rho"):
        solve_riccati_like(A, B, PAPER_Q, 0.09 * np.eye(3), -0.3)  # Remark 1: rho > 0
    with pytest.raises(ValueError, match="symmetric"):
        solve_riccati_like(A, B, np.triu(np.ones((6, 6))) + 6 * np.eye(6), 0.09 * np.eye(3), 0.3)


def test_neurons_formula_and_configuration():
    net = NeuralApproximator()
    assert net.n_neurons == 17
    np.testing.assert_allclose(net.biases, -4 + 0.5 * np.arange(17))
    q2 = np.array([[0.3, -0.1, 0.5], [0.0, 0.0, 0.0]])
    xi = net.features(q2)
    assert xi.shape == (2, 3, 17)
    np.testing.assert_allclose(xi[0, 1], np.tanh(0.7 + net.biases))  # omega = (1, 1, 1)
    np.testing.assert_allclose(xi[1, 2], np.tanh(net.biases))
    theta = np.random.default_rng(0).normal(size=(2, 3, 17))
    np.testing.assert_allclose(net.predict(xi, theta)[0, 1], xi[0, 1] @ theta[0, 1])
    own = NeuralApproximator(5, -1.0, 0.5, omega=np.eye(3), width=2.0)
    np.testing.assert_allclose(own.features(q2)[0, 2], np.tanh(2 * 0.5 - 1 + 0.5 * np.arange(5)))
    with pytest.raises(ValueError, match="n_neurons"):
        NeuralApproximator(0)
    with pytest.raises(ValueError, match="omega"):
        NeuralApproximator(omega=(1, 1))


def _controller(**kw):
    return NNHinfController(hinf_design(0.3), 1.7, 0.004, num_envs=2, eta=2.0, **kw)


def test_control_law_eq27():
    c = _controller()
    c.theta[:] = np.random.default_rng(1).normal(size=c.theta.shape)
    q = np.array([[0.1, 0.2, 0.3], [0.0, 0.0, 0.0]])
    v = np.array([[0.5, -0.2, 0.1], [0.0, 0.0, 0.0]])
    qd, dqd, ddqd = np.zeros((2, 3)), np.full((2, 3), 0.1), np.array([[1.0, 2.0, 3.0]] * 2)
    u = c.wrench(q, v, qd, dqd, ddqd)
    d = c.design
    e = np.concatenate([q - qd, v - dqd], axis=1)
    u0 = -(np.linalg.inv(d.R) @ d.B.T @ d.P @ e.T).T  # eq. 29
    f_hat = np.einsum("bkp,bkp->bk", c.net.features(v), c.theta)
    acc = ddqd - e[:, :3] @ PAPER_K1.T - e[:, 3:] @ PAPER_K2.T + u0 - f_hat
    np.testing.assert_allclose(u, acc * np.array([1.7, 1.7, 0.004]))


def test_adaptation_sign_freeze_and_bounds():
    c = _controller()
    q = np.array([[0.01, 0.0, 0.0], [0.01, 0.0, 0.0]])  # ahead in X: e_X > 0
    z = np.zeros((2, 3))
    c.wrench(q, z, z, z, z)
    c.adapt(0.01, active=np.array([True, False]))
    xi0 = c.net.features(z)[0, 0]
    s = (c.design.B.T @ c.design.P)[0, 0] * 0.01  # (B^T P e)_X
    np.testing.assert_allclose(c.theta[0, 0], 0.01 * 2.0 * xi0 * s)  # +eta Xi^T B^T P e
    assert np.all(c.theta[1] == 0)  # frozen env
    w = _controller(adaptation_sign=-1)
    w.wrench(q, z, z, z, z)
    w.adapt(0.01)
    np.testing.assert_allclose(w.theta[0], -c.theta[0])
    b = _controller(theta_bound=1e-4)
    for _ in range(50):
        b.wrench(q, z, z, z, z)
        b.adapt(0.01)
    assert np.linalg.norm(b.theta, axis=-1).max() <= 1e-4 * (1 + 1e-12)
    lk = _controller(leakage=5.0)
    lk.theta[:] = 1.0
    lk.wrench(0 * q, z, z, z, z)  # e = 0: only the sigma term acts
    lk.adapt(0.01)
    np.testing.assert_allclose(lk.theta, 1.0 - 0.01 * 5.0 * 2.0)
    c.reset([0])
    assert np.all(c.theta == 0)


def test_sampling_limits_erratum_8():
    # docs/design.md, erratum 8: about 15 ms, 1.8 ms and 0.45 ms (2/|pole|)
    for rho, h in zip(PAPER_RHOS, (0.0154, 0.00177, 0.000444)):
        assert abs(max_stable_period(rho) - h) / h < 0.01
    d = hinf_design(0.3)
    assert is_sampled_stable(d, 0.01) and not is_sampled_stable(hinf_design(0.1), 0.01)
    assert 1.4 < gain_margin(d, 0.01) < 1.7
    assert not is_sampled_stable(d, 0.01, margin=2.0)
    r = min_stable_rho(0.01)
    assert is_sampled_stable(hinf_design(r * 1.001), 0.01)
    assert not is_sampled_stable(hinf_design(r * 0.999), 0.01)
    r2 = min_stable_rho(0.01, margin=2.0, eta=10.0)
    assert r2 > r and is_sampled_stable(hinf_design(r2 * 1.001), 0.01, 2.0, 10.0)
    with pytest.raises(ValueError, match=r"rho=0.1 .*10 ms"):
        check_sampling(hinf_design(0.1), 0.01)
    # the transition matrix is the exact ZOH discretisation: compare with expm of the augmented
    # continuous system for one axis-free random gain
    h = 0.003
    Phi = sampled_closed_loop(d, h)
    A0 = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]])
    M = sla.expm(np.block([[A0, d.B], [np.zeros((3, 9))]]) * h)
    np.testing.assert_allclose(Phi, M[:6, :6] - M[:6, 6:] @ d.total_gain, atol=1e-12)


def test_sampled_prediction_matches_simulation():
    """rho = 0.1 is predicted stable at 1 ms and unstable at 2.5 ms (limit 1.77 ms): check it on
    the simulator with the u0-only law (no coordination limits: unbounded force mode)."""
    from baselines.coordination import minimax_distribution
    from coop_env import CoopPushCore, grasp_matrix

    out = {}
    for h in (0.001, 0.0025):
        core = CoopPushCore(1, task="paper", preset="none", f_max=None, action_mode="force",
                            termination=None, control_dt=h, physics_dt=h, max_cycles=10**6)
        core.reset(seed=0)
        c = NNHinfController(hinf_design(0.1), core.cfg.body.mass, core.cfg.body.inertia,
                             use_nn=False)
        errs = []
        for _ in range(int(0.4 / h)):
            s = core.state().astype(float)
            u = c.wrench(s[:, :3], s[:, 3:6], s[:, 6:9], s[:, 9:12], s[:, 12:15])
            if not np.all(np.isfinite(u)) or np.abs(u).max() > 1e7:
                errs.append(np.inf)
                break
            res = minimax_distribution(grasp_matrix(core.W, s[:, 2]), u, 0.8)
            core.step_forces(res.forces)
            errs.append(float(core.errors()[0][0]))
        out[h] = errs
    e_ok, e_bad = np.array(out[0.001]), np.array(out[0.0025])
    assert np.all(np.diff(e_ok[10:]) < 0) and e_ok[-1] < 0.5  # converging from 1.1 m
    assert not np.isfinite(e_bad[-1]) or e_bad[-1] > 10.0  # diverged
