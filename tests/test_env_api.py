"""PettingZoo and Gymnasium API checkers on every preset and task."""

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
    "ignore:reset options .* not used:UserWarning",  # PettingZoo's API tests reset with a placeholder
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
    assert set(info) == {"pos_err", "theta_err", "max_normal", "normal_force", "tangential_force",
                         "normal_forces", "tangential_forces", "friction_power", "time"}
    fn = par.core.forces[0, :, 0]
    assert info["normal_force"] == pytest.approx(fn[1])
    np.testing.assert_allclose(info["normal_forces"], fn)
    assert info["max_normal"] == pytest.approx(fn.max())
    assert info["time"] == pytest.approx(0.05)
    assert isinstance(info["pos_err"], float) and isinstance(rew["finger_0"], float)
    assert len({r for r in rew.values()}) == 1  # shared reward
    par.max_cycles = 2  # PettingZoo's parallel_api_test sets the horizon as an attribute
    par.reset(seed=1)
    assert not any(par.step(act)[3].values()) and all(par.step(act)[3].values())
    assert par.core.cfg.max_cycles == 2 and par.agents == []
    with pytest.raises(ValueError, match="max_cycles"):
        par.max_cycles = 0


def test_pettingzoo_and_gymnasium_infos_carry_the_same_keys_and_values() -> None:
    """Same seed and actions: every agent's info holds the Gymnasium info (same keys, same
    values), plus that agent's own forces."""
    from coop_env.layout import AGENT_INFO_KEYS, INFO_KEYS

    par = coop_env.parallel_env(preset="hard", max_cycles=3)
    genv = gym.make("CoopPush-v0", preset="hard", max_cycles=3).unwrapped
    par.reset(seed=4)
    genv.reset(seed=4)
    a = np.array([[0.3, -0.5], [-0.2, 0.9], [0.7, 0.1]], np.float32)
    for _ in range(3):
        _, _, _, trunc, infos = par.step({ag: a[i] for i, ag in enumerate(par.possible_agents)})
        _, _, _, gtrunc, ginfo = genv.step(a.reshape(-1))
        assert set(ginfo) == set(INFO_KEYS)
        for i, ag in enumerate(par.possible_agents):
            assert set(infos[ag]) == set(INFO_KEYS) | set(AGENT_INFO_KEYS)
            for k in INFO_KEYS:
                np.testing.assert_array_equal(infos[ag][k], ginfo[k])
            assert infos[ag]["tangential_force"] == ginfo["tangential_forces"][i]
            assert trunc[ag] == gtrunc
    assert gtrunc and ginfo["friction_power"] <= 0.0


def test_reset_options_set_the_friction_on_every_view() -> None:
    """``reset(options=...)`` of the parallel, AEC and Gymnasium views sets the core's friction
    parameters exactly (read back); the next reset without options draws again."""
    opts = {"mu": 0.42, "mass_scale": 1.1, "mu_f_scale": 0.9}
    par = coop_env.parallel_env(preset="hard")
    aec = coop_env.env(preset="hard")
    genv = gym.make("CoopPush-v0", preset="hard")
    par.reset(seed=0, options=opts)
    aec.reset(seed=0, options=opts)
    genv.reset(seed=0, options=opts)
    for core in (par.core, aec.unwrapped.core, genv.unwrapped.core):
        fp = core.friction_params()
        assert {k: fp[k][0] for k in opts} == opts
        assert core.mass[0] == pytest.approx(1.1 * core.cfg.body.mass)
    par.reset()
    assert par.core.friction_params()["mu"][0] != 0.42
    with pytest.warns(UserWarning, match="not used"):  # PettingZoo's API tests pass a placeholder
        par.reset(options={"options": 1, "mu": 0.5})
    assert par.core.friction_params()["mu"][0] == 0.5
    with pytest.raises(ValueError, match="mu"):
        par.reset(options={"mu": -1.0})
    with pytest.raises(ValueError, match="bogus"):
        genv.reset(options={"bogus": 1})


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
    from train.commands import check as cmd_env

    p = argparse.ArgumentParser()
    cmd_env.add_arguments(p)
    assert cmd_env.run(p.parse_args(["--task", "hold", "--preset", "none", "--cycles", "20"])) == 0
    out = capsys.readouterr().out
    for name in ("parallel_api_test", "api_test", "render_test", "max_cycles_test", "check_env"):
        assert f"PASS {name}" in out or f"PASS gymnasium {name}" in out
    assert cmd_env.run(p.parse_args(["--config", '{"bogus": 1}'])) == 2
    assert "bogus" in capsys.readouterr().out


def test_single_env_step_returns_fresh_arrays() -> None:
    """The single-env step reuses the kernel's result arrays; what it returns is not overwritten
    by the next step (observations and the per-finger info arrays)."""
    import numpy as np

    import coop_env

    env = coop_env.parallel_env()
    env.reset(seed=0)
    acts = {a: np.array([0.2, 0.1], np.float32) for a in env.agents}
    obs1, _, _, _, inf1 = env.step(acts)
    keep = {a: (obs1[a].copy(), inf1[a]["normal_forces"].copy()) for a in obs1}
    env.step({a: np.array([-0.9, 0.8], np.float32) for a in env.agents})
    for a in obs1:
        np.testing.assert_array_equal(obs1[a], keep[a][0])
        np.testing.assert_array_equal(inf1[a]["normal_forces"], keep[a][1])
