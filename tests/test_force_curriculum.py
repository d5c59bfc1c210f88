"""The force-price curriculum of SB3 training (``TrainConfig.final_force_weight``): the reward's
force weight moves linearly from the env's to a final value over the run, in training only."""

from __future__ import annotations

import json

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from coop_env import make_config
from train.config.methods import method
from train.config.settings import TrainConfig
from train.learners.sb3.training import ForceWeightSchedule, train
from train.learners.sb3.vec_env import CoopPushVecEnv

CFG = make_config(task="circle", preset="pressure", max_cycles=40)


def test_force_weight_prices_max_normal_force_and_nothing_else():
    """Same seed, same actions: at weight w the reward is the env's less (w - 0.2) * max_i F_in / F_scale."""
    rng = np.random.default_rng(0)
    plain = CoopPushVecEnv(4, config=CFG, mode="centralized", seed=3)
    priced = CoopPushVecEnv(4, config=CFG, mode="centralized", seed=3)
    assert priced.force_weight == CFG.reward_weights["force"] == 0.2
    priced.force_weight = 0.7
    assert priced.force_weight == pytest.approx(0.7)
    plain.reset(), priced.reset()
    for _ in range(45):  # across an episode end (max_cycles 40)
        a = rng.uniform(-1, 1, (4, 6))
        plain.step_async(a)
        priced.step_async(a)
        o0, r0, d0, _ = plain.step_wait()
        o1, r1, d1, _ = priced.step_wait()
        np.testing.assert_array_equal(o0, o1)
        np.testing.assert_array_equal(d0, d1)
        live = ~d1  # an env that ended is reset by now: its forces are the new episode's
        fmax = priced.core.forces[..., 0].max(axis=1)
        np.testing.assert_allclose(r1[live], (r0 - 0.5 * fmax / CFG.force_scale)[live], rtol=1e-5, atol=1e-5)
    priced.force_weight = 0.2  # back to the env's: the same rewards again
    priced.step_async(a)
    plain.step_async(a)
    np.testing.assert_array_equal(priced.step_wait()[1], plain.step_wait()[1])


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), True, "0.3"])
def test_bad_weights_are_refused_naming_them(bad):
    venv = CoopPushVecEnv(2, config=CFG, mode="centralized")
    with pytest.raises(ValueError, match="force_weight"):
        venv.force_weight = bad
    with pytest.raises(ValueError, match="final_force_weight"):
        TrainConfig(mode="centralized", final_force_weight=bad).validate()


def test_overlap_is_refused():
    with pytest.raises(ValueError, match="final_force_weight.*overlap"):
        TrainConfig(mode="centralized", final_force_weight=0.4, overlap=True).validate()


def test_schedule_is_linear_in_the_runs_progress():
    venv = CoopPushVecEnv(2, config=CFG, mode="centralized")
    s = ForceWeightSchedule(venv, 0.6, total=1000)
    assert [s.weight(n) for n in (0, 250, 1000, 5000)] == pytest.approx([0.2, 0.3, 0.6, 0.6])


def test_training_moves_the_weight_and_the_label_says_so(tmp_path):
    """A short run ends with the training env at the final weight (set per rollout), its
    config.json keeps the setting and the reports name it after both weights."""
    tc = TrainConfig(mode="centralized", n_envs=4, n_steps=8, timesteps=64, eval_freq=0,
                     final_force_weight=0.5)
    seen = []

    class Spy(BaseCallback):
        def _on_rollout_start(self) -> None:  # runs after the schedule's (it comes first)
            seen.append(self.training_env.unwrapped.force_weight)

        def _on_step(self) -> bool:
            return True

    meta = train(CFG, tc, tmp_path / "r", progress_bar=False, verbose=0, callbacks=[Spy()])
    assert seen == pytest.approx([0.2 + 0.3 * k / 2 for k in range(2)])  # 2 rollouts of 32 steps
    assert json.loads((tmp_path / "r" / "config.json").read_text())["training"]["final_force_weight"] == 0.5
    m = method("centralized")
    assert m.label(meta["env_config"], meta["training"]) == "centralized-f0.2to0.5"
    heavy = make_config(task="circle", preset="pressure", reward_weights={"force": 0.3}).to_dict()
    assert m.label(heavy, {"final_force_weight": 0.5}) == "centralized-f0.3to0.5"
    assert m.label(heavy, {"final_force_weight": None}) == "centralized-f0.3"
