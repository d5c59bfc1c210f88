"""The excess-force reward shaping of SB3 training (``TrainConfig.excess_weight``): the force the
fingers spend beyond the least that applies their wrench (eq. 37), priced in the training reward."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.coordination import least_max_normal, minimax_distribution
from coop_env import make_config
from train.config.methods import method
from train.config.settings import TrainConfig
from train.learners.sb3.vec_env import CoopPushVecEnv
from train.learners.sb3.venvs import build_training_venv

CFG = make_config(task="circle", preset="pressure", max_cycles=40)


def test_least_max_normal_is_the_minimax_need_of_the_forces_wrench():
    W, N = CFG.grasp.W, CFG.n_fingers
    lp = minimax_distribution(W, np.array([[2.0, -1.0, 0.01], [0.0, 0.0, 0.0]]), CFG.mu_f, CFG.f_max)
    forces = lp.forces.reshape(2, N, 2)
    np.testing.assert_allclose(least_max_normal(W, forces, CFG.mu_f, CFG.f_max), lp.max_normal, atol=1e-9)
    # raising every normal force by a null-space force inside the cones leaves the need unchanged
    null = np.linalg.svd(W)[2][3:]
    squeeze = (null.T @ np.linalg.lstsq(null.T[0::2], np.ones(N), rcond=None)[0]).reshape(N, 2)
    got = least_max_normal(W, forces + 2.0 * squeeze, CFG.mu_f, CFG.f_max)
    np.testing.assert_allclose(got, lp.max_normal, rtol=1e-6, atol=1e-9)
    assert np.all((forces + 2.0 * squeeze)[..., 0].max(axis=1) > got + 1.0)
    with pytest.raises(ValueError, match="forces"):
        least_max_normal(W, forces.reshape(2, -1), CFG.mu_f)


def test_shaping_subtracts_the_weighted_excess_and_nothing_else():
    """Same seed, same actions: the shaped reward is the env's less excess_weight * excess / F_scale,
    the excess is >= 0 and positive for forces that squeeze, and the episodes are the same."""
    rng = np.random.default_rng(0)
    plain = CoopPushVecEnv(4, config=CFG, mode="centralized", seed=3)
    shaped = CoopPushVecEnv(4, config=CFG, mode="centralized", seed=3, excess_weight=2.5)
    o0, o1 = plain.reset(), shaped.reset()
    for _ in range(45):  # across an episode end (max_cycles 40)
        a = rng.uniform(-1, 1, (4, 6))
        plain.step_async(a)
        shaped.step_async(a)
        o0, r0, d0, _ = plain.step_wait()
        o1, r1, d1, _ = shaped.step_wait()
        x = shaped.excess_force()
        np.testing.assert_array_equal(o0, o1)
        np.testing.assert_array_equal(d0, d1)
        assert np.all(x >= 0)
        live = ~d1  # an env that ended is reset by now: its forces are the new episode's
        np.testing.assert_allclose(r1[live], (r0 - 2.5 * x / CFG.force_scale)[live], rtol=1e-5, atol=1e-5)
        assert np.all(r1 <= r0 + 1e-6)
    assert np.any(x > 0.1)  # random pushes squeeze


def test_the_planners_own_forces_have_no_excess():
    """The residual env with a zero residual applies the planner's LP distribution: no excess."""
    venv = CoopPushVecEnv(3, config=CFG, mode="centralized", residual=True, seed=0, excess_weight=1.0)
    venv.reset()
    for _ in range(10):
        venv.step_async(np.zeros((3, 6)))
        venv.step_wait()
        assert np.all(venv.excess_force() < 1e-6 * CFG.f_max)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), True, "1"])
def test_bad_excess_weight_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="excess_weight"):
        CoopPushVecEnv(2, config=CFG, mode="centralized", excess_weight=bad)
    with pytest.raises(ValueError, match="excess_weight"):
        TrainConfig(mode="centralized", excess_weight=bad).validate()


def test_training_stack_and_label_carry_the_weight():
    tc = TrainConfig(mode="centralized", n_envs=2, excess_weight=0.5)
    tc.validate()
    venv0, _ = build_training_venv(CFG, tc, seed=0)
    assert venv0.excess_weight == 0.5
    m = method("centralized")
    assert m.label(CFG.to_dict(), {"excess_weight": 0.5}) == "centralized-x0.5"
    assert m.label(CFG.to_dict(), {"excess_weight": 0.0}) == m.label(CFG.to_dict()) == "centralized"
