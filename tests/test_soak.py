"""Soak: no NaN or inf in observations or rewards over 100k random-action steps."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from coop_env.presets import PRESETS
from coop_env.trajectories import TASKS

ENVS = 500
STEPS = 50  # per preset: 4 presets x 500 envs x 50 steps = 100k env steps
#: two tasks per preset, so that all six tasks are soaked
TASK_PAIRS = {p: (TASKS[(2 * i) % len(TASKS)], TASKS[(2 * i + 1) % len(TASKS)])
              for i, p in enumerate(PRESETS)}


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("half", [0, 1])
def test_random_actions_stay_finite(preset: str, half: int) -> None:
    """Random and extreme (+-1) actions, autoreset on, every task (two per preset)."""
    rng = np.random.default_rng(PRESETS.index(preset))
    task = TASK_PAIRS[preset][half]
    vec = gym.make_vec("CoopPush-v0", num_envs=ENVS // 2, preset=preset, task=task,
                       max_cycles=20)
    obs, _ = vec.reset(seed=123)
    assert np.isfinite(obs).all()
    n_done = 0
    for k in range(STEPS):
        if k % 5 == 4:
            act = rng.choice([-1.0, 1.0], size=(ENVS // 2, 6)).astype(np.float32)
        else:
            act = rng.uniform(-1, 1, (ENVS // 2, 6)).astype(np.float32)
        obs, rew, term, trunc, info = vec.step(act)
        assert np.isfinite(obs).all(), f"non-finite observation at step {k}"
        assert np.isfinite(rew).all(), f"non-finite reward at step {k}"
        assert np.isfinite(vec.core.state()).all()
        n_done += int((term | trunc).sum())
    assert n_done > ENVS // 2  # episodes ended and were reset along the way


def test_unbounded_force_mode_kilonewton_pushes_stay_finite() -> None:
    """The paper reproduction's regime: f_max=None, kN-scale forces."""
    rng = np.random.default_rng(0)
    vec = gym.make_vec("CoopPush-v0", num_envs=200, task="paper", preset="paper", f_max=None,
                       action_mode="force", max_cycles=25)
    vec.reset(seed=0)
    for _ in range(50):
        fn = rng.exponential(300.0, (200, 3))
        ft = rng.uniform(-1, 1, (200, 3)) * fn
        act = np.stack([fn, ft], -1).reshape(200, 6)
        obs, rew, *_ = vec.step(act)
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
