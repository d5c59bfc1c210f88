"""Multi-step determinism (PettingZoo's ``parallel_seed_test`` checks one step only)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import coop_env
from coop_env.presets import PRESETS

STEPS = 500


def rollout(seed: int | None, preset: str, steps: int = STEPS, env=None, action_seed: int = 7,
            **cfg):
    """Random-action rollout; returns the per-step records and the env. ``termination=None`` so
    that random pushing is not cut short (random forces spin the object off track quickly)."""
    env = env or coop_env.parallel_env(preset=preset, termination=None, **cfg)
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    rec = {"obs0": np.stack([obs[a] for a in env.possible_agents]), "cw": env.core.cw[0].copy(),
           "mu": float(env.core.mu[0]), "obs": [], "rew": [], "state": [], "info": [],
           "done": []}
    for _ in range(steps):
        if not env.agents:
            break
        act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(act)
        rec["obs"].append(np.stack([obs[a] for a in obs]))
        rec["rew"].append([rew[a] for a in rew])
        rec["state"].append(env.state())
        rec["info"].append([(i["pos_err"], i["theta_err"], i["max_normal"], i["normal_force"],
                             i["tangential_force"], i["time"], *i["normal_forces"])
                            for i in infos.values()])
        rec["done"].append([term[a] or trunc[a] for a in term])
    return {k: np.asarray(v) for k, v in rec.items()}, env


def assert_same(a: dict, b: dict) -> None:
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("preset", PRESETS)
def test_same_seed_identical_500_step_rollouts(preset: str) -> None:
    a, _ = rollout(3, preset)
    b, _ = rollout(3, preset)
    assert len(a["rew"]) == STEPS
    assert_same(a, b)
    assert np.all(np.isfinite(a["obs"])) and np.all(np.isfinite(a["rew"]))


@pytest.mark.parametrize("preset", ["pressure", "hard", "paper"])
def test_different_seeds_differ(preset: str) -> None:
    a, ea = rollout(3, preset, steps=100)
    b, eb = rollout(4, preset, steps=100)
    # different hidden friction (cell weights mu p_k, or the paper preset's scales)
    if preset == "paper":
        assert (ea.core.sF[0], ea.core.sT[0]) != (eb.core.sF[0], eb.core.sT[0])
    else:
        assert not np.allclose(a["cw"], b["cw"])
        assert a["mu"] != b["mu"]
    # different trajectories under the same actions
    assert not np.allclose(a["state"][:, :3], b["state"][:, :3])


def test_friction_differs_for_same_reference_under_none_vs_pressure() -> None:
    a, _ = rollout(5, "none", steps=1)
    b, _ = rollout(5, "pressure", steps=1)
    assert a["mu"] == 0.5 and not np.allclose(a["cw"], b["cw"])


def test_reset_without_seed_continues_the_stream_deterministically() -> None:
    runs = []
    for _ in range(2):
        env = coop_env.parallel_env(preset="hard", termination=None)
        first, _ = rollout(11, "hard", steps=50, env=env)
        second, _ = rollout(None, "hard", steps=50, env=env)  # reset(seed=None)
        third, _ = rollout(None, "hard", steps=50, env=env)
        runs.append((first, second, third))
    for x, y in zip(runs[0], runs[1]):
        assert_same(x, y)
    first, second, third = runs[0]
    assert not np.allclose(first["cw"], second["cw"])  # the stream advanced: new episode
    assert not np.allclose(second["cw"], third["cw"])


def test_unseeded_envs_differ() -> None:
    a, _ = rollout(None, "pressure", steps=1)
    b, _ = rollout(None, "pressure", steps=1)
    assert not np.allclose(a["cw"], b["cw"])


def test_views_agree_on_the_same_seed() -> None:
    """ParallelEnv, Gymnasium env, vector env 0 and the batched core follow one trajectory."""
    cfg = {"preset": "hard", "task": "figure8", "termination": None}
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (200, 3, 2)).astype(np.float32)
    par = coop_env.parallel_env(**cfg)
    cen = gym.make("CoopPush-v0", **cfg)
    vec = gym.make_vec("CoopPush-v0", num_envs=3, **cfg)
    core = coop_env.CoopPushCore(num_envs=2, **cfg)
    o_p, _ = par.reset(seed=9)
    o_c, _ = cen.reset(seed=9)
    o_v, _ = vec.reset(seed=9)
    o_b = core.reset(seed=9)
    np.testing.assert_array_equal(np.concatenate(list(o_p.values())), o_c)
    np.testing.assert_array_equal(o_c, o_v[0])
    np.testing.assert_array_equal(o_c, o_b[0].reshape(-1))
    for a in acts:
        o_p, r_p, *_ = par.step({f"finger_{i}": a[i] for i in range(3)})
        o_c, r_c, *_ = cen.step(a.reshape(-1))
        o_v, r_v, *_ = vec.step(np.stack([a.reshape(-1)] * 3))
        o_b, r_b, *_ = core.step(np.stack([a, a]))
        assert r_p["finger_0"] == r_c == r_v[0] == r_b[0]
    np.testing.assert_array_equal(np.concatenate(list(o_p.values())), o_c)
    np.testing.assert_array_equal(o_c, o_v[0])
    np.testing.assert_array_equal(o_c, o_b[0].reshape(-1))
    np.testing.assert_array_equal(par.state(), cen.unwrapped.state())
    # vector env 1 is seeded with 9 + 1 (Gymnasium convention), unlike core env 1 (spawned)
    assert not np.array_equal(vec.unwrapped.core.cw[1], core.cw[1])
    single = coop_env.parallel_env(**cfg)
    single.reset(seed=10)
    np.testing.assert_array_equal(single.core.cw[0], vec.unwrapped.core.cw[1])
