"""Bad input at step time raises a clear error and leaves the env's state unchanged."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import coop_env

GOOD = np.array([0.1, -0.2], np.float32)


def snapshot(core) -> dict:
    snap = core.get_snapshot()
    snap["_rng_keys"], snap["_rng_ctr"] = core._rng_keys.copy(), core._rng_ctr.copy()
    snap["_state"] = core.state()
    return snap


def assert_unchanged(before: dict, core) -> None:
    after = snapshot(core)
    for k, v in before.items():
        np.testing.assert_array_equal(v, after[k], err_msg=k)


def fresh(**cfg):
    env = coop_env.parallel_env(termination=None, **cfg)
    env.reset(seed=0)
    env.step({a: GOOD for a in env.agents})
    return env


BAD_ACTIONS = [
    # (value for finger_1, exception, words the message must contain)
    (np.array([np.nan, 0.0]), ValueError, ["finger_1", "finite"]),
    (np.array([0.0, np.inf]), ValueError, ["finger_1", "finite"]),
    (np.array([-np.inf, 0.0], np.float32), ValueError, ["finger_1", "finite"]),
    (np.zeros(3), ValueError, ["finger_1", "(2,)", "(3,)"]),
    (np.zeros((1, 2)), ValueError, ["finger_1", "(2,)", "(1, 2)"]),
    (0.5, ValueError, ["finger_1", "(2,)"]),
    ([0.1], ValueError, ["finger_1", "(2,)"]),
    ([[0.1], [0.2, 0.3]], ValueError, ["finger_1", "(2,)"]),  # ragged
    (np.array(["a", "b"]), TypeError, ["finger_1", "real numeric"]),
    ("ab", TypeError, ["finger_1", "real numeric"]),
    (np.array([object(), object()]), TypeError, ["finger_1", "object"]),
    (None, TypeError, ["finger_1"]),
    (np.array([1 + 2j, 0]), TypeError, ["finger_1", "complex"]),
    (np.array([True, False]), TypeError, ["finger_1", "bool"]),
]


@pytest.mark.parametrize(("bad", "exc", "words"), BAD_ACTIONS)
def test_bad_action_values(bad, exc, words) -> None:
    env = fresh()
    before = snapshot(env.core)
    agents = env.agents[:]
    with pytest.raises(exc) as err:
        env.step({"finger_0": GOOD, "finger_1": bad, "finger_2": GOOD})
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    assert_unchanged(before, env.core)
    assert env.agents == agents
    env.step({a: GOOD for a in env.agents})  # still usable


@pytest.mark.parametrize("good", [
    np.array([1, 0]), np.array([1, 0], np.int8), np.array([3, 1], np.uint16), [0.5, -0.5],
    (0.1, 0.2), np.array([0.0, 1.0], np.float16), np.array([2.0, -5.0]),  # out of range: clipped
])
def test_any_real_numeric_dtype_is_accepted(good) -> None:
    env = fresh()
    env.step({"finger_0": good, "finger_1": GOOD, "finger_2": GOOD})
    f = env.core.forces[0, 0]
    a = np.clip(np.asarray(good, float), -1, 1)
    assert f[0] == pytest.approx(30.0 * (a[0] + 1) / 2)


@pytest.mark.parametrize(("actions", "words"), [
    ({"finger_0": GOOD, "finger_1": GOOD}, ["missing", "finger_2"]),
    ({}, ["missing", "finger_0"]),
    ({"finger_0": GOOD, "finger_1": GOOD, "finger_2": GOOD, "finger_3": GOOD},
     ["unknown", "finger_3"]),
    ({"finger_0": GOOD, "finger_1": GOOD, "finger_2": GOOD, "robot": GOOD}, ["unknown", "robot"]),
    ({"finger_0": GOOD, "finger_1": GOOD, "finger_x": GOOD}, ["missing", "finger_2"]),
])
def test_missing_and_unknown_agents(actions, words) -> None:
    env = fresh()
    before = snapshot(env.core)
    with pytest.raises(ValueError) as err:
        env.step(actions)
    for w in words:
        assert w in str(err.value)
    assert_unchanged(before, env.core)


def test_actions_not_a_dict() -> None:
    env = fresh()
    before = snapshot(env.core)
    with pytest.raises(TypeError, match="dict"):
        env.step(np.zeros((3, 2)))
    assert_unchanged(before, env.core)


def test_step_before_reset_and_after_done() -> None:
    env = coop_env.parallel_env(max_cycles=2)
    with pytest.raises(ValueError, match="before reset"):
        env.step({a: GOOD for a in env.possible_agents})
    env.reset(seed=0)
    for _ in range(2):
        env.step({a: GOOD for a in env.agents})
    assert env.agents == []
    before = snapshot(env.core)
    with pytest.raises(ValueError, match="done"):
        env.step({a: GOOD for a in env.possible_agents})
    with pytest.raises(ValueError, match="done"):
        env.step({})
    assert_unchanged(before, env.core)
    env.reset()
    env.step({a: GOOD for a in env.agents})


@pytest.mark.parametrize(("bad", "exc"), [
    (np.array([np.nan, 0.0]), ValueError), (np.zeros(3), ValueError), (np.array(["x", "y"]), TypeError),
])
def test_aec_env_bad_action_raises_on_its_own_step_and_env_recovers(bad, exc) -> None:
    aec = coop_env.env(termination=None)
    aec.reset(seed=0)
    core = aec.unwrapped.core
    aec.step(GOOD)
    assert aec.agent_selection == "finger_1"
    before = snapshot(core)
    with pytest.raises(exc, match="finger_1"):
        aec.step(bad)
    assert_unchanged(before, core)
    assert aec.agent_selection == "finger_1"  # the bad action was not taken
    aec.step(GOOD)  # a good action for the same agent is accepted
    aec.step(GOOD)  # the last agent's action steps the simulator
    assert core.steps[0] == 1


@pytest.mark.parametrize(("bad", "exc"), [
    (np.full(6, np.nan), ValueError), (np.zeros(5), ValueError), (np.zeros((3, 2)), ValueError),
    (np.array(["x"] * 6), TypeError), (None, TypeError),
])
def test_centralized_env_bad_actions(bad, exc) -> None:
    env = gym.make("CoopPush-v0", termination=None).unwrapped
    env.reset(seed=0)
    before = snapshot(env.core)
    with pytest.raises(exc, match="action"):
        env.step(bad)
    assert_unchanged(before, env.core)


def test_centralized_env_step_after_end() -> None:
    env = gym.make("CoopPush-v0", max_cycles=1).unwrapped
    with pytest.raises(ValueError, match="reset"):
        env.step(np.zeros(6, np.float32))
    env.reset(seed=0)
    *_, trunc, _ = env.step(np.zeros(6, np.float32))
    assert trunc
    with pytest.raises(ValueError, match="reset"):
        env.step(np.zeros(6, np.float32))


@pytest.mark.parametrize(("bad", "exc"), [
    (np.full((4, 6), np.inf), ValueError), (np.zeros((4, 5)), ValueError),
    (np.zeros(6), ValueError), (np.zeros((4, 6), dtype=object), TypeError),
])
def test_vector_env_bad_actions(bad, exc) -> None:
    vec = gym.make_vec("CoopPush-v0", num_envs=4)
    vec.reset(seed=0)
    core = vec.unwrapped.core
    before = snapshot(core)
    with pytest.raises(exc, match="actions"):
        vec.step(bad)
    assert_unchanged(before, core)
