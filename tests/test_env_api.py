"""PettingZoo and Gymnasium API checkers on every preset and task (issue 2, "Tests")."""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

import coop_env
from coop_env.parallel import CoopPushParallelEnv
from coop_env.presets import PRESETS
from coop_env.trajectories import TASKS

pytestmark = pytest.mark.filterwarnings(
    "ignore:.*infinity.*:UserWarning",  # the observation Box is unbounded by design
)

CASES = [(p, t) for p in PRESETS for t in TASKS]


@pytest.mark.parametrize(("preset", "task"), CASES)
def test_pettingzoo_and_gymnasium_checkers(preset: str, task: str) -> None:
    cfg = {"preset": preset, "task": task}
    parallel_api_test(coop_env.parallel_env(**cfg), num_cycles=30)
    api_test(coop_env.env(**cfg), num_cycles=10)
    # render checks are exercised per preset in test_render_test; keep this one fast
    check_env(gym.make("CoopPush-v0", **cfg).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("preset", PRESETS)
def test_render_test(preset: str) -> None:
    render_test(lambda render_mode=None: coop_env.env(preset=preset, render_mode=render_mode))


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_check_env_with_render_modes() -> None:
    """check_env also builds the env through its spec in every declared render mode."""
    check_env(gym.make("CoopPush-v0", render_mode="rgb_array").unwrapped)


def test_pettingzoo_seed_and_state_tests() -> None:
    seed_test(lambda: coop_env.env(termination=None), num_cycles=50)
    parallel_seed_test(lambda: coop_env.parallel_env(termination=None), num_cycles=50)
    state_test(coop_env.env(), coop_env.parallel_env())


def test_max_cycles_test_on_modules() -> None:
    max_cycles_test(coop_env)
    max_cycles_test(coop_env.coop_push_v0)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_force_action_mode_unbounded() -> None:
    """The paper-reproduction configuration: forces in newtons, no F_max."""
    cfg = {"task": "paper", "preset": "paper", "f_max": None, "action_mode": "force"}
    par = coop_env.parallel_env(**cfg)
    space = par.action_space("finger_0")
    assert space.low.tolist() == [0.0, -np.inf] and space.high.tolist() == [np.inf, np.inf]
    parallel_api_test(par, num_cycles=20)
    api_test(coop_env.env(**cfg), num_cycles=10)
    check_env(gym.make("CoopPush-v0", **cfg).unwrapped, skip_render_check=True)
    env = gym.make("CoopPush-v0", **{**cfg, "f_max": 50.0})
    assert env.action_space.high.tolist() == [50.0, np.inf] * 3


def test_spaces_metadata_and_state() -> None:
    par = coop_env.parallel_env()
    assert isinstance(par, CoopPushParallelEnv)
    assert par.metadata["name"] == "coop_push_v0"
    assert par.metadata["is_parallelizable"] is True
    assert par.metadata["render_fps"] == pytest.approx(100.0)
    assert par.possible_agents == ["finger_0", "finger_1", "finger_2"]
    assert par.observation_space("finger_1") is par.observation_space("finger_1")
    assert par.action_space("finger_1") is par.action_space("finger_1")
    assert par.observation_space("finger_0").shape == (21,)
    assert par.action_space("finger_0") == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert par.state_space.shape == (22,)
    with pytest.raises(ValueError, match="finger_9"):
        par.action_space("finger_9")
    obs, infos = par.reset(seed=0)
    assert set(obs) == set(infos) == set(par.agents)
    s = par.state()
    assert s.shape == (22,) and s.dtype == np.float32 and par.state_space.contains(s)
    np.testing.assert_allclose(s[:3], par.core.q[0], rtol=1e-6)
    # per-agent observations differ only in the contact block and the one-hot index
    np.testing.assert_array_equal(obs["finger_0"][:14], obs["finger_2"][:14])
    assert obs["finger_2"][18:].tolist() == [0.0, 0.0, 1.0]
    assert coop_env.parallel_env(control_dt=0.02, physics_dt=0.002).metadata["render_fps"] == 50


def test_infos_and_truncation_at_max_cycles() -> None:
    par = coop_env.parallel_env(max_cycles=5, termination=None)
    par.reset(seed=1)
    act = {a: np.array([0.2, -0.3], np.float32) for a in par.agents}
    for k in range(5):
        obs, rew, term, trunc, infos = par.step(act)
        assert not any(term.values())
        assert all(trunc.values()) == (k == 4)
    assert par.agents == []
    info = infos["finger_1"]
    assert set(info) == {"pos_err", "theta_err", "max_normal", "normal_force",
                         "tangential_force", "normal_forces", "time"}
    fn = par.core.forces[0, :, 0]
    assert info["normal_force"] == pytest.approx(fn[1])
    np.testing.assert_allclose(info["normal_forces"], fn)
    assert info["max_normal"] == pytest.approx(fn.max())
    assert info["time"] == pytest.approx(0.05)
    assert isinstance(info["pos_err"], float) and isinstance(rew["finger_0"], float)
    assert len({r for r in rew.values()}) == 1  # shared reward


def test_aec_view_and_state() -> None:
    aec = coop_env.env(task="line")
    aec.reset(seed=0)
    assert aec.state().shape == (22,)
    assert aec.unwrapped.metadata["name"] == "coop_push_v0"
    raw = coop_env.raw_env()
    raw.reset(seed=0)
    assert raw.agent_selection == "finger_0"


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_cli_check_passes(capsys: pytest.CaptureFixture[str]) -> None:
    from train import cmd_env

    p = argparse.ArgumentParser()
    cmd_env.add_arguments(p)
    assert cmd_env.run(p.parse_args(["--task", "hold", "--preset", "none", "--cycles", "20"])) == 0
    out = capsys.readouterr().out
    for name in ("parallel_api_test", "api_test", "render_test", "max_cycles_test", "check_env"):
        assert f"PASS {name}" in out or f"PASS gymnasium {name}" in out
    assert cmd_env.run(p.parse_args(["--config", '{"bogus": 1}'])) == 2
    assert "bogus" in capsys.readouterr().out
