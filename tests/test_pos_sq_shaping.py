"""The quadratic position-error shaping of SB3 training (``TrainConfig.pos_sq_weight``): the
transient's large errors priced in the training reward as the rms error weighs them."""

from __future__ import annotations

import numpy as np
import pytest

from coop_env import make_config
from coop_env.layout import REWARD_POS_SCALE
from train.config.methods import method
from train.config.settings import TrainConfig
from train.learners.sb3.vec_env import CoopPushVecEnv
from train.learners.sb3.venvs import build_training_venv
from train.learners.sb3.wrench import WrenchVecEnv

CFG = make_config(task="circle", preset="pressure", max_cycles=40)


@pytest.mark.parametrize("cls, mode, act", [(CoopPushVecEnv, "shared", 2), (WrenchVecEnv, "centralized", 3)])
def test_shaping_subtracts_the_weighted_squared_error_and_nothing_else(cls, mode, act):
    """Same seed, same actions: the shaped reward is the env's less w (|e_p| / scale)^2 of the step's
    position error (the core's, one per env, on every slot), and the episodes are the same."""
    rng = np.random.default_rng(1)
    plain = cls(4, config=CFG, mode=mode, seed=5)
    shaped = cls(4, config=CFG, mode=mode, seed=5)
    shaped.pos_sq_weight = 3.0
    spe = plain.slots_per_env
    plain.reset(), shaped.reset()
    errs = []
    for _ in range(45):  # across an episode end (max_cycles 40)
        a = rng.uniform(-1, 1, (plain.num_envs, act))
        plain.step_async(a)
        shaped.step_async(a)
        o0, r0, d0, _ = plain.step_wait()
        o1, r1, d1, _ = shaped.step_wait()
        np.testing.assert_array_equal(o0, o1)
        np.testing.assert_array_equal(d0, d1)
        live = ~d1  # an env that ended is reset by now: its error is the new episode's
        err = np.repeat(plain.core.errors()[0], spe)  # the step's position error, per slot
        gap = r0 - r1
        np.testing.assert_allclose(gap[live], (3.0 * (err / REWARD_POS_SCALE) ** 2)[live], rtol=1e-4, atol=1e-6)
        assert np.all(gap >= -1e-6)
        errs.append(gap)
    assert np.concatenate(errs).max() > 1e-4  # random pushes leave the reference


@pytest.mark.parametrize("bad", [-1.0, float("inf"), True, "1"])
def test_bad_pos_sq_weight_is_refused_naming_it(bad):
    venv = CoopPushVecEnv(2, config=CFG, mode="centralized")
    with pytest.raises(ValueError, match="pos_sq_weight"):
        venv.pos_sq_weight = bad
    assert venv.pos_sq_weight == 0.0
    with pytest.raises(ValueError, match="pos_sq_weight"):
        TrainConfig(mode="centralized", pos_sq_weight=bad).validate()


def test_training_stack_and_label_carry_the_weight():
    tc = TrainConfig(mode="centralized", n_envs=2, pos_sq_weight=5.0)
    tc.validate()
    venv0, _ = build_training_venv(CFG, tc, seed=0)
    assert venv0.pos_sq_weight == 5.0
    m = method("centralized")
    assert m.label(CFG.to_dict(), {"pos_sq_weight": 5.0, "excess_weight": 1.0}) == "centralized-x1-q5"
    assert m.label(CFG.to_dict(), {"pos_sq_weight": 0.0}) == "centralized"
