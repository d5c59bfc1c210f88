"""Environments pickle: a copy made before or after ``reset`` (or in the middle of an episode) steps
exactly like the original, random streams included (what ships an env to another process)."""

from __future__ import annotations

import pickle
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import coop_env
from coop_env import CoopPushCore

CONFIG = {"task": "hold", "preset": "hard", "max_cycles": 12}
MEMORY = {**CONFIG, "memory": {"integral_tau": 0.2, "last_force": True}}


def _parallel(env: Any, steps: int, seed: int | None) -> list[Any]:
    """A rollout with sampled actions over episode ends; the reset after an end continues the stream."""
    out: list[Any] = []
    if seed is not None:
        out.append(env.reset(seed=seed)[0])
    for _ in range(steps):
        if not env.agents:
            out.append(env.reset()[0])
        acts = {a: env.action_space(a).sample() for a in env.agents}
        out.append(env.step(acts))
        out.append(env.state())
    return out


def _aec(env: Any, steps: int, seed: int | None) -> list[Any]:
    out: list[Any] = []
    if seed is not None:
        env.reset(seed=seed)
    for _ in range(steps):
        agent = env.agent_selection
        obs, rew, term, trunc, info = env.last()
        out.append((agent, obs, rew, term, trunc, sorted(info.items())))
        if term or trunc:
            env.step(None)
            if not env.agents:
                env.reset()
        else:
            env.step(env.action_space(agent).sample())
    return out


def _gym(env: Any, steps: int, seed: int | None) -> list[Any]:
    out: list[Any] = []
    if seed is not None:
        env.action_space.seed(seed)
        out.append(env.reset(seed=seed))
    for _ in range(steps):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        out.append((obs, rew, term, trunc, sorted(info.items())))
        if term or trunc:
            out.append(env.reset())
    return out


def _vector(env: Any, steps: int, seed: int | None) -> list[Any]:
    out: list[Any] = []
    if seed is not None:
        env.action_space.seed(seed)
        out.append(env.reset(seed=seed))
    for _ in range(steps):
        out.append(env.step(env.action_space.sample()))
    return out


def _core(core: CoopPushCore, steps: int, seed: int | None) -> list[Any]:
    out: list[Any] = []
    if seed is not None:
        out.append(core.reset(seed=seed))
    rng = np.random.default_rng(len(out) + core.steps.sum())
    for _ in range(steps):
        out.append(core.step(rng.uniform(-1, 1, (core.num_envs, core.n_fingers, 2)), autoreset=True))
    out.append(core.reset())  # continues every env's stream
    return out


def _equal(a: Any, b: Any) -> None:
    """Recursive equality of rollouts: arrays bit for bit, dicts by key, sequences element-wise."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _equal(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _equal(x, y)
    elif isinstance(a, np.ndarray) and a.dtype == object:
        for x, y in zip(a, b):
            _equal(x, y)
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


VIEWS: dict[str, tuple[Callable[..., Any], Callable[..., list[Any]]]] = {
    "parallel_env": (lambda **kw: coop_env.parallel_env(**kw), _parallel),
    "env (AEC)": (lambda **kw: coop_env.env(**kw), _aec),
    "coop_push_v0.parallel_env": (lambda **kw: coop_env.coop_push_v0.parallel_env(**kw), _parallel),
    "gymnasium.make": (lambda **kw: gym.make("CoopPush-v0", **kw), _gym),
    "gymnasium.make_vec": (lambda **kw: gym.make_vec("CoopPush-v0", num_envs=3,
                                                     vectorization_mode="vector_entry_point", **kw), _vector),
    "CoopPushCore": (lambda **kw: CoopPushCore(num_envs=70, **kw), _core),  # the threaded kernels
}


def _seed_spaces(env: Any, seed: int) -> None:
    if hasattr(env, "possible_agents"):
        for i, a in enumerate(env.possible_agents):
            env.action_space(a).seed(seed + i)


@pytest.mark.parametrize("config", [CONFIG, MEMORY], ids=["default", "memory"])
@pytest.mark.parametrize("view", list(VIEWS))
def test_a_copy_steps_exactly_like_the_original(view: str, config: dict) -> None:
    make, roll = VIEWS[view]
    # copied before reset: the same first episode and everything after it
    env = make(**config)
    _seed_spaces(env, 1)
    copy = pickle.loads(pickle.dumps(env))
    _equal(roll(env, 20, seed=3), roll(copy, 20, seed=3))
    # copied in the middle of an episode, past an episode end: the same continuation and next resets
    roll(env, 7, seed=None)
    copy = pickle.loads(pickle.dumps(env))
    _equal(roll(env, 30, seed=None), roll(copy, 30, seed=None))
    # the copy is independent of the original
    core = copy.unwrapped.core if hasattr(copy, "unwrapped") and hasattr(copy.unwrapped, "core") else (
        copy if isinstance(copy, CoopPushCore) else getattr(copy, "core", None))
    if core is None:  # the AEC wrappers
        core = copy.env.env.core if hasattr(copy.env, "env") else copy.env.core
    original = pickle.loads(pickle.dumps(core))
    assert core._state.q is core.q and core._fr.cw is core.cw  # the bundles view the copy's own arrays
    core.step(np.zeros((core.num_envs, core.n_fingers, 2)))
    assert not np.array_equal(core.t, original.t)


def test_a_rendering_env_pickles_without_its_renderer() -> None:
    env = coop_env.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    copy = pickle.loads(pickle.dumps(env))
    assert copy._renderer is None and env._renderer is not None
    np.testing.assert_array_equal(copy.render(), frame)
