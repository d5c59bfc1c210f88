"""Physics properties (a)-(f) (docs/design.md, "Model"): stiction, sliding, dissipation, quadrature accuracy,
coming to rest, and time-step convergence, at the default settings."""

import numpy as np
import pytest

from coop_env import CoopPushCore
from coop_env.core import FRICTION_EPS
from coop_env.friction import (
    GRAVITY,
    cell_weights,
    friction_wrench,
    max_friction_torque,
    polygon_quadrature,
)

PRESETS = ["none", "paper", "pressure", "hard"]


def force_core(preset="none", **kw):
    kw.setdefault("task", "hold")
    return CoopPushCore(1, preset=preset, f_max=None, action_mode="force", termination=None,
                        max_cycles=100_000, **kw)


def centroid_push(core, magnitude):
    """Finger 0 of the paper grasp pushes along its normal, whose line passes the centroid."""
    assert abs(core.W[2, 0]) < 1e-12
    f = np.zeros((1, core.n_fingers, 2))
    f[0, 0, 0] = magnitude
    return f


@pytest.mark.parametrize("preset", ["none", "pressure"])
def test_a_push_below_friction_limit_stays_put(preset):
    core = force_core(preset)
    core.reset(seed=3)
    q0 = core.q.copy()
    limit = core.mu[0] * core.mass[0] * GRAVITY
    f = centroid_push(core, 0.5 * limit)
    for _ in range(100):  # 1 s
        core.step_forces(f)
    assert np.hypot(*core.v[0, :2]) < 1e-3
    assert abs(core.v[0, 2]) < 1e-3
    assert np.abs(core.q - q0).max() < 1e-4  # creep below 0.1 mm in 1 s


@pytest.mark.parametrize("preset", ["none", "pressure"])
def test_b_push_above_limit_slides_with_coulomb_deceleration(preset):
    core = force_core(preset)
    core.reset(seed=5)
    m, limit = core.mass[0], core.mu[0] * core.mass[0] * GRAVITY
    f = centroid_push(core, 2 * limit)
    speeds = []
    for _ in range(50):
        core.step_forces(f)
        speeds.append(np.hypot(*core.v[0, :2]))
    acc = (speeds[-1] - speeds[9]) / (40 * core.cfg.control_dt)
    expected = (2 * limit - limit) / m
    assert acc == pytest.approx(expected, rel=0.01)
    assert abs(core.v[0, 2]) < 1e-6  # centre of pressure under the centroid: no spin


@pytest.mark.parametrize("preset", PRESETS)
def test_c_friction_never_adds_energy(preset):
    core = CoopPushCore(256, preset=preset, task="random", termination=None)
    core.reset(seed=11)
    rng = np.random.default_rng(0)
    worst = -np.inf
    for _ in range(150):
        core.step(rng.uniform(-1, 1, (256, core.n_fingers, 2)))
        worst = max(worst, core.friction_power.max())
    assert worst <= 1e-12


def test_d_friction_wrench_matches_fine_reference_quadrature():
    core = CoopPushCore(1, preset="pressure")
    fine = polygon_quadrature(core.body, 190)
    assert fine.n_cells >= 100_000
    rng = np.random.default_rng(0)
    # centres of rotation inside and around the body, plus generic twists
    cor = rng.uniform(-0.15, 0.15, (300, 2))
    w = rng.choice([-1.0, 1.0], 300) * rng.uniform(0.1, 3.0, 300)
    twists = np.concatenate([np.stack([w * cor[:, 1], -w * cor[:, 0], w], 1),
                             rng.normal(size=(200, 3)) * [0.1, 0.1, 1.0]])
    inside = 0
    for seed in range(3):
        core.reset(seed=seed)
        field, mg = core.fields[0], core.mass[0] * GRAVITY
        coarse_w = core.cw[0]
        fine_w = core.mu[0] * cell_weights(field, fine, mg)
        got = friction_wrench(twists, core.quad.points, coarse_w, FRICTION_EPS,
                              core.smoothing_length)
        ref = friction_wrench(twists, fine.points, fine_w)
        t_max = max_friction_torque(fine.points, fine_w)
        assert np.abs(got[:, :2] - ref[:, :2]).max() < 0.01 * core.mu[0] * mg
        assert np.abs(got[:, 2] - ref[:, 2]).max() < 0.01 * t_max
        inside += 1
    assert inside == 3


def test_d_kernel_torque_matches_reference_wrench():
    """The compiled kernel's friction equals the numpy reference: spin-down over a tiny step."""
    core = force_core("pressure", control_dt=1e-6, physics_dt=1e-6)
    core.reset(seed=2)
    core.v[0] = [0.02, -0.01, 2.0]
    twist = np.array([[0.02, -0.01, 2.0]])
    c, s = np.cos(core.q[0, 2]), np.sin(core.q[0, 2])
    twist[0, :2] = [c * 0.02 + s * -0.01, -s * 0.02 + c * -0.01]
    ref = friction_wrench(twist, core.quad.points, core.cw[0], FRICTION_EPS,
                          core.smoothing_length)[0]
    core.step_forces(np.zeros((1, 3, 2)))
    np.testing.assert_allclose(core.friction[0], ref, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("preset", PRESETS)
def test_e_released_object_comes_to_rest_and_stays(preset):
    core = force_core(preset)
    core.reset(seed=7)
    core.v[0] = [0.4, -0.3, 4.0]
    zero = np.zeros((1, 3, 2))
    for _ in range(300):
        core.step_forces(zero)
    q_rest = core.q.copy()
    assert np.abs(core.v).max() < 1e-8
    for _ in range(200):
        core.step_forces(zero)
        assert np.abs(core.v).max() < 1e-8
    assert np.abs(core.q - q_rest).max() < 1e-9


def _smooth_episode(physics_dt, preset, seed):
    core = CoopPushCore(1, preset=preset, task="circle", termination=None, physics_dt=physics_dt)
    core.reset(seed=seed)
    rng = np.random.default_rng(seed)
    phase, freq = rng.uniform(0, 2 * np.pi, (3, 2)), rng.uniform(0.5, 3.0, (3, 2))
    for k in range(200):  # 2 s at 100 Hz
        a = np.sin(freq * k * core.cfg.control_dt + phase) * 0.8 - 0.2 * np.array([1.0, 0.0])
        core.step(a[None])
    return core.q[0].copy()


@pytest.mark.parametrize("preset,seed", [("pressure", 0), ("pressure", 1), ("paper", 2),
                                         ("hard", 3), ("hard", 2)])  # hard 2 spins at ~50 rad/s
def test_f_default_step_matches_ten_times_smaller_step(preset, seed):
    from coop_env.config import DEFAULTS

    h = DEFAULTS["physics_dt"]
    coarse, fine = _smooth_episode(h, preset, seed), _smooth_episode(h / 10, preset, seed)
    assert np.hypot(*(coarse[:2] - fine[:2])) < 1e-3
    assert abs(coarse[2] - fine[2]) < 0.01


@pytest.mark.parametrize("preset", ["pressure", "hard"])
def test_cell_loads_are_the_fitted_field_on_the_quadrature(preset):
    core = CoopPushCore(300, preset=preset)
    core.reset(seed=5)
    for i in range(0, 300, 37):
        ref = core.mu[i] * cell_weights(core.fields[i], core.quad, core.mass[i] * GRAVITY)
        np.testing.assert_allclose(core.cw[i], ref, rtol=1e-9)


def test_pressure_fit_weakens_fields_it_cannot_tilt_positively():
    from coop_env.friction import PressureField, fit_pressure

    core = CoopPushCore(1, preset="hard")
    q, v = core.quad, core.body.vertices
    cells = (q.points[:, 0].copy(), q.points[:, 1].copy(), q.areas, v[:, 0].copy(), v[:, 1].copy())
    coef, lam, loads = np.zeros(5), np.zeros(2), np.zeros(q.n_cells)
    fit_pressure(np.zeros(5), np.zeros(2), core.body.radius, *cells, coef, lam, loads)
    np.testing.assert_allclose(loads, q.areas / q.areas.sum())
    # strong field, centre too far out at first: weakened (not dropped) until positive
    fit_pressure(np.array([6.0, -6.0, 5.0, 4.0, 5.0]), np.array([0.9 * core.body.radius, 0.0]),
                 core.body.radius, *cells, coef, lam, loads)
    assert loads.sum() == pytest.approx(1.0) and (loads > 0).all()
    assert 0 < np.abs(coef).max() < 6.0
    np.testing.assert_allclose(loads, cell_weights(PressureField(coef, lam, core.body.radius), q, 1.0), rtol=1e-9)


def test_newton_solve_does_not_stall_under_random_pushes():
    """Fast spin makes the float32 objective noisy near the solution; the line search allows for
    that rounding, so Newton keeps its ~1 cell pass per substep instead of backtracking to the
    iteration cap."""
    core = CoopPushCore(256)
    core.reset(seed=0)
    rng = np.random.default_rng(0)
    passes = []
    for _ in range(60):
        core.step(rng.uniform(-1, 1, (256, 3, 2)))
        passes.append(core.newton_iters.copy())
        if core.done.any():
            core.reset(env_ids=core.done)
    passes = np.concatenate(passes)
    assert np.mean(np.abs(core.v[:, 2])) > 1.0  # the regime the test is about: spinning objects
    assert passes.mean() < 2.0 * core.cfg.n_substeps and np.percentile(passes, 99) < 4 * core.cfg.n_substeps
