"""The batched Gymnasium VectorEnv against SyncVectorEnv over the single env, same seeds."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import coop_env
from coop_env.vector import CoopPushVectorEnv

B = 4


def make_pair(mode: AutoresetMode, **cfg):
    vec = gym.make_vec("CoopPush-v0", num_envs=B, vectorization_mode="vector_entry_point",
                       autoreset_mode=mode, **cfg)
    sync = SyncVectorEnv([lambda: gym.make("CoopPush-v0", **cfg) for _ in range(B)],
                         autoreset_mode=mode)
    return vec, sync


def assert_info_equal(a: dict, b: dict, path: str = "info") -> None:
    assert set(a) == set(b), (path, sorted(a), sorted(b))
    for k in a:
        if isinstance(a[k], dict):
            assert_info_equal(a[k], b[k], f"{path}[{k}]")
        elif k == "final_obs":
            for x, y in zip(a[k], b[k]):
                assert (x is None and y is None) or np.array_equal(x, y), path
        else:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{path}[{k}]")
            assert np.asarray(a[k]).dtype == np.asarray(b[k]).dtype, (path, k)


def test_make_vec_returns_the_batched_env() -> None:
    vec = gym.make_vec("CoopPush-v0", num_envs=B)
    assert isinstance(vec, CoopPushVectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.observation_space.shape == (B, 63) and vec.action_space.shape == (B, 6)
    assert vec.single_observation_space.shape == (63,)
    assert vec.core.num_envs == B


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("cfg", [
    {"max_cycles": 7, "termination": None},  # truncation autoresets
    {"preset": "hard", "max_cycles": 40},    # random pushing also terminates (~12 steps)
])
def test_matches_sync_vector_env(mode: AutoresetMode, cfg: dict) -> None:
    vec, sync = make_pair(mode, **cfg)
    o1, i1 = vec.reset(seed=5)
    o2, i2 = sync.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    assert_info_equal(i1, i2)
    rng = np.random.default_rng(1)
    n_done = 0
    for _ in range(45):
        act = rng.uniform(-1, 1, (B, 6)).astype(np.float32)
        r1 = vec.step(act)
        r2 = sync.step(act)
        for x, y, name in zip(r1[:4], r2[:4], ("obs", "reward", "terminated", "truncated")):
            np.testing.assert_array_equal(x, y, err_msg=name)
            assert np.asarray(x).dtype == np.asarray(y).dtype, name
        assert_info_equal(r1[4], r2[4])
        n_done += int(np.sum(r1[2] | r1[3]))
    assert n_done >= B  # the comparison went through autoresets
    # seed=None continues every env's stream identically
    np.testing.assert_array_equal(vec.reset()[0], sync.reset()[0])


def test_seed_list_and_reset_mask() -> None:
    vec, sync = make_pair(AutoresetMode.NEXT_STEP, termination=None)
    seeds = [3, None, 8, 1]
    np.testing.assert_array_equal(vec.reset(seed=[3, 4, 8, 1])[0], sync.reset(seed=[3, 4, 8, 1])[0])
    act = np.zeros((B, 6), np.float32)
    vec.step(act)
    sync.step(act)
    mask = np.array([True, False, True, False])
    o1, _ = vec.reset(seed=seeds, options={"reset_mask": mask})
    o2, _ = sync.reset(seed=seeds, options={"reset_mask": mask.copy()})
    np.testing.assert_array_equal(o1, o2)
    assert vec.core.steps.tolist() == [0, 1, 0, 1]
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(B, bool)})
    with pytest.raises(ValueError, match="length"):
        vec.reset(seed=[1, 2])


def test_reset_options_set_the_friction_of_the_reset_envs() -> None:
    """Friction options reach the core (read back), for the masked envs only, as SyncVectorEnv
    passes them to each env; unknown keys raise."""
    vec, sync = make_pair(AutoresetMode.NEXT_STEP, preset="hard")
    vec.reset(seed=2)
    sync.reset(seed=2)
    before = vec.core.friction_params()
    mask = np.array([False, True, True, False])
    opts = {"mu": 0.35, "mass_scale": 1.15}
    o1, _ = vec.reset(options={"reset_mask": mask, **opts})
    o2, _ = sync.reset(options={"reset_mask": mask.copy(), **opts})
    np.testing.assert_array_equal(o1, o2)
    fp = vec.core.friction_params()
    assert fp["mu"].tolist() == [before["mu"][0], 0.35, 0.35, before["mu"][3]]
    assert fp["mass_scale"][1:3].tolist() == [1.15, 1.15]
    act = np.full((B, 6), 0.3, np.float32)
    np.testing.assert_array_equal(vec.step(act)[0], sync.step(act)[0])
    vec.reset(options={"mu": [0.31, 0.32, 0.33, 0.34]})  # one row per env
    assert vec.core.friction_params()["mu"].tolist() == [0.31, 0.32, 0.33, 0.34]
    with pytest.raises(ValueError, match="bogus"):
        vec.reset(options={"bogus": 1})


def test_env_i_matches_single_env_seeded_s_plus_i() -> None:
    vec = gym.make_vec("CoopPush-v0", num_envs=B, preset="hard")
    obs, _ = vec.reset(seed=20)
    for i in range(B):
        single = gym.make("CoopPush-v0", preset="hard")
        o, _ = single.reset(seed=20 + i)
        np.testing.assert_array_equal(obs[i], o)
        np.testing.assert_array_equal(vec.core.cw[i], single.unwrapped.core.cw[0])


def test_next_step_autoreset_ignores_the_action_of_a_finished_env() -> None:
    vec = gym.make_vec("CoopPush-v0", num_envs=2, max_cycles=2, termination=None)
    vec.reset(seed=0)
    a = np.zeros((2, 6), np.float32)
    vec.step(a)
    _, _, _, trunc, _ = vec.step(a)
    assert trunc.all()
    obs, rew, term, trunc, info = vec.step(np.full((2, 6), 0.9, np.float32))
    assert rew.tolist() == [0.0, 0.0] and not term.any() and not trunc.any()
    assert "pos_err" not in info  # no env reported step metrics (as SyncVectorEnv)
    assert vec.core.steps.tolist() == [0, 0] and np.all(vec.core.forces == 0.0)


def test_finished_env_with_broken_state_is_reset_not_integrated() -> None:
    vec = gym.make_vec("CoopPush-v0", num_envs=2, max_cycles=1)
    vec.reset(seed=0)
    vec.step(np.zeros((2, 6), np.float32))  # both truncated
    vec.unwrapped.core.v[1] = np.nan  # as after a non-finite termination
    obs, rew, term, trunc, _ = vec.step(np.zeros((2, 6), np.float32))
    assert np.isfinite(obs).all() and rew.tolist() == [0.0, 0.0]
    assert np.isfinite(vec.unwrapped.core.v).all()


def test_disabled_autoreset_requires_manual_reset() -> None:
    vec = gym.make_vec("CoopPush-v0", num_envs=2, max_cycles=1, autoreset_mode="Disabled")
    assert vec.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    vec.reset(seed=0)
    vec.step(np.zeros((2, 6), np.float32))
    with pytest.raises(ValueError, match="reset_mask"):
        vec.step(np.zeros((2, 6), np.float32))
    vec.reset(options={"reset_mask": np.array([True, True])})
    vec.step(np.zeros((2, 6), np.float32))


def test_step_before_reset() -> None:
    vec = coop_env.vector.CoopPushVectorEnv(num_envs=2)
    with pytest.raises(ValueError, match="reset"):
        vec.step(np.zeros((2, 6), np.float32))


def test_render_rgb_array_tuple() -> None:
    vec = gym.make_vec("CoopPush-v0", num_envs=2, render_mode="rgb_array")
    vec.reset(seed=0)
    frames = vec.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    assert all(f.shape[2] == 3 and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])
    vec.close()
