"""The SB3 VecEnv adapter (train/learners/sb3/vec_env.py): SB3 checks, slot layout, episode ends, seeding."""

import numpy as np
import pytest

from coop_env import CoopPushCore, make_config
from coop_env.layout import state_layout
from train.learners.sb3.vec_env import CoopPushVecEnv, check_vecenv


class ZeroPolicy:
    """Stand-in residual base: a constant action, records resets."""

    def __init__(self, value=0.0):
        self.value = value
        self.resets = []

    def reset(self, env_ids=None):
        self.resets.append(None if env_ids is None else list(np.atleast_1d(env_ids)))

    def act_batch(self, obs, state):
        return np.full((obs.shape[0], obs.shape[1], 2), self.value)


@pytest.mark.parametrize("mode", ["shared", "centralized", "ctde"])
def test_sb3_style_checks_pass(mode):
    venv = CoopPushVecEnv(3, mode=mode, seed=1, max_cycles=7)
    check_vecenv(venv, n_steps=16)  # crosses two auto-resets
    N = 3
    slots = 3 if mode == "centralized" else 3 * N
    assert venv.num_envs == slots
    odim = {"shared": 21, "centralized": 3 * 21, "ctde": 21 + 6}[mode]  # ctde: own obs, finger forces
    assert venv.observation_space.shape == (odim,)
    assert venv.action_space.shape == ((2 * N,) if mode == "centralized" else (2,))


def test_residual_checks_and_base_resets():
    base = ZeroPolicy(-0.2)
    venv = CoopPushVecEnv(2, mode="shared", residual=True, baseline_policy=base, seed=0,
                          max_cycles=5)
    check_vecenv(venv, n_steps=6)
    assert [1 for r in base.resets if r is not None]  # reset at auto-reset for the ended envs
    venv.reset()
    applied = venv.applied_actions(np.ones((6, 2), np.float32))
    np.testing.assert_allclose(applied, np.clip(-0.2 + 0.5, -1, 1))


def test_slots_map_to_agents_and_actions_route():
    M, N = 2, 3
    venv = CoopPushVecEnv(M, mode="shared", seed=3)
    obs = venv.reset()
    core_obs = venv.core.observations()
    for k in range(M * N):
        i, j = k // N, k % N
        np.testing.assert_array_equal(obs[k], core_obs[i, j])
        assert np.argmax(obs[k][18:]) == j  # agent one-hot
    assert venv.get_attr("agent") == [f"finger_{k % N}" for k in range(M * N)]
    assert venv.get_attr("env_index", [4]) == [1]
    act = np.zeros((M * N, 2), np.float32)
    act[4] = [0.5, -0.25]  # env 1, finger 1
    venv.step(act)
    f = venv.core.forces
    f_max = venv.cfg.f_max
    assert f[1, 1, 0] == pytest.approx(f_max * 0.75)
    assert f[1, 1, 1] == pytest.approx(-0.25 * 0.8 * f_max * 0.75)
    assert f[0, 1, 0] == pytest.approx(f_max * 0.5)


def test_centralized_and_ctde_layout():
    c = CoopPushVecEnv(2, mode="centralized", seed=0)
    obs = c.reset()
    np.testing.assert_array_equal(obs[1], c.core.observations()[1].ravel())
    act = np.zeros((2, 6), np.float32)
    act[1, 4] = 1.0  # env 1, finger 2, normal
    c.step(act)
    assert c.core.forces[1, 2, 0] == pytest.approx(c.cfg.f_max)
    d = CoopPushVecEnv(2, mode="ctde", seed=0)
    obs = d.reset()
    d.step(np.full((6, 2), 0.3, np.float32))
    obs = d.step(np.full((6, 2), -0.2, np.float32))[0]
    np.testing.assert_array_equal(obs[5, :21], d.core.observations()[1, 2])
    forces = d.core.state()[1, state_layout(3).finger_forces]
    assert np.all(forces[::2] > 0)  # every finger's last applied (F_n, F_t)
    np.testing.assert_array_equal(obs[5, 21:], forces)
    w = CoopPushVecEnv(2, mode="ctde", seed=0, critic_state="state")  # the layout of earlier runs
    assert w.observation_space.shape == (21 + 22,)
    np.testing.assert_array_equal(w.reset()[5, 21:], w.core.state()[1])
    with pytest.raises(ValueError, match="critic_state"):
        CoopPushVecEnv(2, mode="ctde", critic_state="pose")


def test_truncation_reported_as_time_limit():
    venv = CoopPushVecEnv(2, mode="shared", seed=0, max_cycles=4)
    venv.reset()
    zero = np.zeros((6, 2), np.float32)
    for _ in range(3):
        _, _, dones, infos = venv.step(zero)
        assert not dones.any() and all("terminal_observation" not in i for i in infos)
    obs, _, dones, infos = venv.step(zero)
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (21,)
    # the returned observation starts the next episode (reference at t = 0)
    assert np.all(venv.core.steps == 0)
    assert not np.array_equal(obs[0], infos[0]["terminal_observation"])


def test_termination_is_not_truncation():
    # an impossible position tolerance terminates every episode on the first step
    venv = CoopPushVecEnv(2, mode="centralized", seed=0, termination={"pos": 1e-9, "theta": 10.0})
    venv.reset()
    _, rew, dones, infos = venv.step(np.zeros((2, 6), np.float32))
    assert dones.all()
    assert all(i["TimeLimit.truncated"] is False for i in infos)
    assert np.all(rew < 0)  # termination penalty


def test_seeding_reproducible():
    def rollout(seed):
        v = CoopPushVecEnv(2, mode="shared", max_cycles=6)
        v.seed(seed)
        out = [v.reset()]
        rng = np.random.default_rng(0)
        for _ in range(10):
            out.append(v.step(rng.uniform(-1, 1, (6, 2)).astype(np.float32))[0])
        return np.stack(out)

    a, b, c = rollout(5), rollout(5), rollout(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # env 0 of the adapter == a single core reset with the same seed
    single = CoopPushCore(1, config=make_config()).reset(seed=5)
    v = CoopPushVecEnv(3, mode="shared", seed=5)
    np.testing.assert_array_equal(v.reset()[:3], single[0])


def test_fixed_seed_replays_episodes():
    v = CoopPushVecEnv(2, mode="shared", seed=9, fixed_seed=True)
    a = v.reset()
    v.step(np.zeros((6, 2), np.float32))
    np.testing.assert_array_equal(v.reset(), a)
    w = CoopPushVecEnv(2, mode="shared", seed=9)
    w.reset()
    assert not np.array_equal(w.reset(), a)  # training envs draw fresh episodes


def test_attr_and_method_access():
    v = CoopPushVecEnv(2, mode="shared", seed=0)
    v.reset()
    assert v.get_attr("render_mode") == [None] * 6
    mu = v.get_attr("mu")
    assert mu[0] == mu[2] and mu[3] == v.core.mu[1]
    v.set_attr("tag", 7, indices=[1])
    assert v.get_attr("tag") == [None, 7, None, None, None, None]
    st = v.env_method("state", indices=[0, 1])
    assert len(st) == 2 and st[0].shape == (2, 22)
    assert v.env_is_wrapped(object) == [False] * 6
    assert v.render() is None
    with pytest.raises(AttributeError):
        v.get_attr("no_such_attribute")


def test_works_with_sb3_wrappers_and_evaluate_policy():
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    raw = CoopPushVecEnv(2, mode="shared", seed=0, max_cycles=10)
    mon = VecMonitor(raw)
    venv = VecNormalize(mon, norm_reward=False)
    venv.reset()
    total = np.zeros(6)
    for _ in range(10):
        _, r, dones, infos = venv.step(np.zeros((6, 2), np.float32))
        total += r
    assert dones.all()
    for k in range(6):
        assert infos[k]["episode"]["l"] == 10
        assert infos[k]["episode"]["r"] == pytest.approx(total[k], rel=1e-5)
    # the N slots of an environment carry the team return
    assert infos[0]["episode"]["r"] == pytest.approx(infos[2]["episode"]["r"])
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=48, seed=0, device="cpu")
    mean, std = evaluate_policy(model, venv, n_eval_episodes=6, deterministic=True)
    assert np.isfinite(mean) and np.isfinite(std)


def test_rejects_bad_arguments():
    with pytest.raises(ValueError, match="mode"):
        CoopPushVecEnv(1, mode="nope")
    with pytest.raises(ValueError, match="num_envs"):
        CoopPushVecEnv(0)
    v = CoopPushVecEnv(1, mode="shared")
    with pytest.raises(ValueError, match="shape"):
        v.step_async(np.zeros((2, 2)))


def test_centralized_slots_match_gymnasium_env():
    """A centralized policy trained on the adapter acts on ``CoopPush-v0`` unchanged."""
    gym = pytest.importorskip("gymnasium")
    try:
        env = gym.make("CoopPush-v0", max_cycles=20)
    except gym.error.Error:
        pytest.skip("CoopPush-v0 not registered")
    o, _ = env.reset(seed=5)
    v = CoopPushVecEnv(1, mode="centralized", seed=5, max_cycles=20)
    np.testing.assert_array_equal(v.reset()[0], o)
    a = np.linspace(-1, 1, 6).astype(np.float32)
    o2, r, *_ = env.step(a)
    s2, r2, _, _ = v.step(a[None])
    np.testing.assert_allclose(s2[0], o2, rtol=1e-6)
    assert r2[0] == pytest.approx(r, rel=1e-6)


def test_stagger_cuts_only_the_first_episodes_at_random_lengths():
    T, M = 12, 16
    venv = CoopPushVecEnv(M, mode="centralized", seed=5, stagger=True, max_cycles=T, termination=None)
    check_vecenv(venv, n_steps=3)
    venv.seed(5)
    venv.reset()
    ends: list[list[int]] = [[] for _ in range(M)]
    for t in range(1, 3 * T + 1):
        _, _, dones, infos = venv.step(np.zeros((M, 6), np.float32))
        for i in np.flatnonzero(dones):
            assert infos[i]["TimeLimit.truncated"] and "terminal_observation" in infos[i]
            ends[i].append(t)
    first = [e[0] for e in ends]
    assert len(set(first)) > 4 and min(first) >= 1 and max(first) <= T  # spread over the episode
    for e in ends:  # afterwards: full episodes of max_cycles steps
        assert all(b - a == T for a, b in zip(e, e[1:], strict=False))
    # the same seed gives the same cuts; without stagger every env runs max_cycles steps
    again = CoopPushVecEnv(M, mode="centralized", seed=5, stagger=True, max_cycles=T, termination=None)
    again.reset()
    np.testing.assert_array_equal(again._cut, first)
    plain = CoopPushVecEnv(M, mode="centralized", seed=5, max_cycles=T, termination=None)
    plain.reset()
    for t in range(1, T + 1):
        _, _, dones, _ = plain.step(np.zeros((M, 6), np.float32))
        assert dones.all() == (t == T) and dones.any() == (t == T)
