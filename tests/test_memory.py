"""The optional memory channels of the observation (``memory`` keyword, ``layout.MEMORY_CHANNELS``):
off by default and then invisible; on, computed by the step kernel as its definition says, reset with
the episode, and present in every view with the spaces' shapes."""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import coop_env
from coop_env import CoopPushCore, make_config
from coop_env import layout as L
from coop_env.config import add_env_arguments, env_config_from_args

MEMORY = {"integral_tau": 0.3, "last_force": True}
N = 3
BASE = L.obs_dim(N)  # 18 + N
MEM_OBS, MEM_STATE = BASE + 5, L.state_dim(N) + 3


def _rollout(core: CoopPushCore, steps: int, seed: int = 0, autoreset: bool = False):
    rng = np.random.default_rng(seed)
    out = [core.reset(seed=seed)]
    rew = []
    for _ in range(steps):
        obs, r, *_ = core.step(rng.uniform(-1, 1, (core.num_envs, N, 2)), autoreset=autoreset)
        out.append(obs)
        rew.append(r)
    return np.array(out), np.array(rew)


def test_layout_appends_the_channels_after_agent_id() -> None:
    O = L.obs_layout(N, MEMORY)
    assert O.err_integral == slice(BASE, BASE + 3) and O.last_force == slice(BASE + 3, BASE + 5)
    assert O.dim == MEM_OBS and L.obs_layout(N, ["last_force"]).last_force == slice(BASE, BASE + 2)
    S = L.state_layout(N, MEMORY)  # the state carries the stored integral (the forces it has already)
    assert S.names[-1] == "err_integral" and S.dim == MEM_STATE and "last_force" not in S.names
    assert L.obs_layout(N) is L.obs_layout(N, None) is L.obs_layout(N, {"last_force": False})
    assert L.memory_channels(make_config(memory=MEMORY)) == ("err_integral", "last_force")
    with pytest.raises(ValueError, match="channels are"):
        L.obs_layout(N, ["history"])


def test_off_is_the_default_and_changes_nothing_else() -> None:
    assert make_config().memory is None and make_config(memory={"last_force": False}).memory is None
    kw = dict(task="hold", preset="hard", max_cycles=30)
    plain, mem = CoopPushCore(4, **kw), CoopPushCore(4, memory=MEMORY, **kw)
    assert plain.obs_dim == BASE and plain.state().shape == (4, L.state_dim(N))
    o0, r0 = _rollout(plain, 70, autoreset=True)
    o1, r1 = _rollout(mem, 70, autoreset=True)
    np.testing.assert_array_equal(o1[..., :BASE], o0)  # the dynamics and the other entries are unchanged
    np.testing.assert_array_equal(r1, r0)
    np.testing.assert_array_equal(mem.state()[:, : L.state_dim(N)], plain.state())


@pytest.mark.parametrize("B", [1, 70])  # serial and threaded kernels
def test_err_integral_is_the_leaky_integral_of_the_observed_errors(B: int) -> None:
    tau, dt = 0.25, 0.01
    core = CoopPushCore(B, task="figure8", preset="hard", max_cycles=60, memory={"integral_tau": tau})
    O = core.obs_layout
    obs, _ = _rollout(core, 60, seed=3)
    e = obs[:, :, 0, L.ERR_ENTRIES].astype(np.float64)  # the observed pos_err, theta_err (T+1, B, 3)
    z = np.zeros((B, 3))
    np.testing.assert_array_equal(obs[0, :, :, O.err_integral], 0.0)
    for k in range(1, len(obs)):
        z = z + dt * (e[k] - z / tau)  # z <- z + dt (e - z / tau)
        np.testing.assert_allclose(obs[k, :, :, O.err_integral], np.repeat((z / tau)[:, None], N, 1),
                                   rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(core.memory, z / tau, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(core.state()[:, core.state_layout.err_integral], z / tau, rtol=1e-6, atol=1e-7)
    assert np.abs(z / tau).max() > 0.05  # the errors were not all zero


def test_memory_restarts_with_every_episode() -> None:
    core = CoopPushCore(6, task="hold", preset="hard", max_cycles=7, memory=MEMORY)
    O = core.obs_layout
    core.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        core.step(rng.uniform(-1, 1, (6, N, 2)))
    assert (np.abs(core.memory) > 0).all()
    obs = core.reset(env_ids=[1, 4])  # partial reset: those rows restart, the others keep their memory
    for i in range(6):
        restarted = i in (1, 4)
        assert (obs[i, :, O.err_integral] == 0).all() == restarted
        assert (obs[i, :, O.last_force] == 0).all() == restarted
    obs, _, term, trunc, info = core.step(rng.uniform(-1, 1, (6, N, 2)))
    obs, _, term, trunc, info = core.step(rng.uniform(-1, 1, (6, N, 2)), autoreset=True)  # steps 7 end
    ended = info["reset_ids"]
    assert set(ended.tolist()) == {0, 2, 3, 5}
    np.testing.assert_array_equal(obs[ended][:, :, O.span("err_integral", "last_force")], 0.0)
    assert (np.abs(info["final_obs"][:, :, O.err_integral]) > 0).all()


def test_last_force_is_each_fingers_own_applied_force() -> None:
    core = CoopPushCore(3, preset="hard", f_max=40.0, memory={"last_force": True})
    O = core.obs_layout
    assert O.dim == BASE + 2 and core.memory.shape == (3, 0)
    core.reset(seed=2)
    obs, *_ = core.step(np.random.default_rng(1).uniform(-1.3, 1.3, (3, N, 2)))
    np.testing.assert_allclose(obs[:, :, O.last_force], core.forces / 40.0, rtol=1e-6)
    np.testing.assert_allclose(core.observations(), obs)  # the recomputed observations agree


def test_memory_is_deterministic_and_in_the_snapshot() -> None:
    a, b = CoopPushCore(2, memory=MEMORY), CoopPushCore(2, memory=MEMORY)
    oa, _ = _rollout(a, 20, seed=5)
    ob, _ = _rollout(b, 20, seed=5)
    np.testing.assert_array_equal(oa, ob)
    snap = a.get_snapshot()
    assert "memory" in snap
    b.reset(seed=9)
    b.set_snapshot(snap)
    act = np.full((2, N, 2), 0.3)
    np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
    with pytest.raises(ValueError, match="memory"):
        import dataclasses

        a.cfg = dataclasses.replace(a.cfg, memory=None)


def test_every_view_carries_the_channels() -> None:
    par = coop_env.parallel_env(memory=MEMORY)
    assert par.observation_space("finger_1").shape == (MEM_OBS,) and par.state_space.shape == (MEM_STATE,)
    obs, _ = par.reset(seed=0)
    obs, _, _, _, infos = par.step({a: np.array([0.5, 0.2], np.float32) for a in par.agents})
    O = L.obs_layout(N, MEMORY)
    for a in par.possible_agents:
        assert par.observation_space(a).contains(obs[a])
        np.testing.assert_allclose(obs[a][O.last_force], [infos[a]["normal_force"] / 30.0,
                                                          infos[a]["tangential_force"] / 30.0], rtol=1e-6)
    assert par.state().shape == (MEM_STATE,)
    aec = coop_env.env(memory=MEMORY)
    aec.reset(seed=0)
    assert aec.observation_space("finger_0").shape == (MEM_OBS,) and aec.observe("finger_0").shape == (MEM_OBS,)
    genv = gym.make("CoopPush-v0", memory=MEMORY)
    o, _ = genv.reset(seed=0)
    assert genv.observation_space.shape == (N * MEM_OBS,) and genv.observation_space.contains(o)
    o, *_ = genv.step(genv.action_space.sample())
    assert o.shape == (N * MEM_OBS,)
    venv = gym.make_vec("CoopPush-v0", num_envs=3, vectorization_mode="vector_entry_point", memory=MEMORY)
    o, _ = venv.reset(seed=0)
    assert venv.single_observation_space.shape == (N * MEM_OBS,) and o.shape == (3, N * MEM_OBS)
    o, *_ = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(o)
    venv.close()


@pytest.mark.parametrize("mode,critic_state,dim", [
    ("shared", "forces", MEM_OBS), ("centralized", "forces", N * MEM_OBS),
    ("ctde", "forces", MEM_OBS + 2 * N), ("ctde", "state", MEM_OBS + MEM_STATE)])
def test_sb3_adapter_slots_follow_the_layout(mode: str, critic_state: str, dim: int) -> None:
    from train.learners.sb3.vec_env import CoopPushVecEnv

    venv = CoopPushVecEnv(2, mode=mode, seed=0, memory=MEMORY, critic_state=critic_state)
    assert venv.observation_space.shape == (dim,)
    o = venv.reset()
    venv.step_async(np.zeros((venv.num_envs, *venv.action_space.shape), np.float32))
    o, *_ = venv.step_wait()
    assert o.shape == (venv.num_envs, dim)


def test_torchrl_view_carries_the_channels() -> None:
    pytest.importorskip("torchrl")
    from coop_env.torchrl_env import GROUP, CoopPushTorchRLEnv

    env = CoopPushTorchRLEnv(num_envs=2, memory=MEMORY)
    td = env.rollout(3)
    assert env.observation_spec[GROUP, "observation"].shape == (2, N, MEM_OBS)
    assert td[GROUP, "observation"].shape == (2, 3, N, MEM_OBS) and td["state"].shape == (2, 3, MEM_STATE)


def test_readme_documents_the_channels() -> None:
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert L.memory_table() in readme


def test_command_line_flag_is_generated() -> None:
    p = argparse.ArgumentParser()
    add_env_arguments(p)
    assert "--memory" in p.format_help()
    cfg = env_config_from_args(p.parse_args(["--memory", '{"integral_tau": 0.5}']))
    assert cfg.memory == {"integral_tau": 0.5, "last_force": False}
    assert env_config_from_args(p.parse_args([])).memory is None
    assert make_config(**cfg.to_dict()).memory == cfg.memory  # stored run configurations round-trip


@pytest.mark.parametrize("bad,words", [
    ("yes", ["memory", "dict"]),
    ({"tau": 1.0}, ["memory", "tau", "integral_tau"]),
    ({"integral_tau": -1.0}, ["memory['integral_tau']", "positive"]),
    ({"integral_tau": 0.001}, ["memory['integral_tau']", "control_dt"]),
    ({"last_force": "yes"}, ["memory['last_force']", "True or False"]),
])
def test_bad_memory_values_raise_value_errors_naming_the_keyword(bad, words) -> None:
    with pytest.raises(ValueError) as err:
        make_config(memory=bad)
    for w in words:
        assert w in str(err.value), (w, str(err.value))


@pytest.mark.parametrize("mode", ["ctde", "centralized"])
def test_a_run_trained_with_memory_loads_and_acts_on_the_memory_layout(tmp_path, mode) -> None:
    from train.config.settings import TrainConfig
    from train.learners.frameworks import load_policy
    from train.learners.sb3.training import train

    cfg = make_config(task="circle", max_cycles=40, memory=MEMORY)
    tc = TrainConfig(mode=mode, seed=1, timesteps=256, n_envs=2, n_steps=64, n_minibatches=2, n_epochs=1,
                     eval_freq=0, checkpoint_freq=256, net_arch=[8, 8])
    train(cfg, tc, tmp_path / mode, progress_bar=False, verbose=0)
    policy = load_policy(tmp_path / mode, num_envs=2)
    core = CoopPushCore(2, config=cfg)
    obs = core.reset(seed=0)
    actions = policy.act_batch(obs, core.state())
    assert obs.shape == (2, N, MEM_OBS) and actions.shape == (2, N, 2) and np.all(np.abs(actions) <= 1)


@pytest.fixture(scope="module")
def memory_runs(tmp_path_factory):
    """Two tiny centralized runs on circle: "mem" with the channels, "plain" without."""
    from train.config.settings import TrainConfig
    from train.learners.sb3.training import train

    root = tmp_path_factory.mktemp("memory-runs")
    tc = TrainConfig(mode="centralized", seed=1, timesteps=256, n_envs=2, n_steps=64, n_minibatches=2, n_epochs=1,
                     eval_freq=0, checkpoint_freq=256, net_arch=[8, 8])
    for name, memory in (("mem", MEMORY), ("plain", None)):
        train(make_config(task="circle", max_cycles=40, memory=memory), tc, root / name, progress_bar=False,
              verbose=0)
    return root


def assert_same_scores(a: dict, b: dict) -> None:
    """Nested metric dicts equal up to float rounding: with the dependencies installed on 2026-12-25
    a run scored beside another differs from the same run alone in the last digit (not isolated)."""
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], dict):
            assert_same_scores(a[k], b[k])
        else:
            assert a[k] == pytest.approx(b[k], rel=1e-12, abs=1e-15), k


def test_compare_evaluates_runs_with_and_without_memory_on_the_same_episodes(memory_runs, tmp_path) -> None:
    """A run with the channels and one without, in one comparison: each observes its own layout,
    the one without scores as it does alone, and the labels tell them apart."""
    import json

    from train.reports.compare import compare

    both = compare([memory_runs / "mem", memory_runs / "plain"], tmp_path / "both", episodes=2, n_boot=50,
                   verbose=False)
    alone = compare([memory_runs / "plain"], tmp_path / "alone", episodes=2, n_boot=50, verbose=False)
    assert set(both["aggregates"]) == {"baseline", "centralized-mem", "centralized"}
    assert_same_scores(both["aggregates"]["centralized"], alone["aggregates"]["centralized"])
    rows = json.loads((tmp_path / "both" / "results.json").read_text())["runs"]
    assert [r["method"] for r in rows] == ["centralized-mem", "centralized"]


def test_evaluate_takes_runs_with_and_without_memory_in_one_call(memory_runs, capsys) -> None:
    """``coop-push evaluate`` evaluates each run with its own memory channels on the same episodes
    (before, the second run was refused as trained on another env config)."""
    import json

    from train.cli import main

    def results(*policies: str) -> dict:
        assert main(["evaluate", "--policy", *policies, "--episodes", "2", "--json"]) == 0
        return json.loads(capsys.readouterr().out)["results"]

    mem, plain = str(memory_runs / "mem"), str(memory_runs / "plain")
    together = results("baseline", mem, plain)
    assert set(together) == {"baseline", "mem", "plain"}
    assert_same_scores(together["plain"], results(plain)["plain"])
    assert_same_scores(together["mem"], results(mem)["mem"])


def test_evaluation_config_takes_only_the_runs_memory() -> None:
    """The run's memory channels replace the asked ones; every other option stays the asked one
    (check_env_config still refuses a run trained on another task)."""
    from train.runs.run_dir import Run, check_env_config, evaluation_config

    run = Run(path=Path("r"), meta={"env_config": make_config(task="figure8", memory=MEMORY).to_dict()},
              checkpoint=Path("r"))
    asked = make_config(task="circle")
    got = evaluation_config(run, asked)
    assert got.task == "circle" and got.memory == make_config(memory=MEMORY).memory
    same = make_config(task="figure8", memory=MEMORY)
    assert evaluation_config(run, same) is same
    with pytest.raises(ValueError, match="task"):
        check_env_config(run, got)


def test_evaluate_names_runs_of_the_same_basename_apart(memory_runs, tmp_path, capsys) -> None:
    """Two runs both called s0 in different folders get a row each (before, the second
    overwrote the first's under one name), and a policy given twice is refused."""
    import json
    import shutil

    from train.cli import main

    for src, dst in (("plain", "x/s0"), ("mem", "y/s0")):
        shutil.copytree(memory_runs / src, tmp_path / dst)
    assert main(["evaluate", "--policy", "baseline", str(tmp_path / "x/s0"), str(tmp_path / "y/s0"),
                 "--episodes", "2", "--json"]) == 0
    results = json.loads(capsys.readouterr().out)["results"]
    assert set(results) == {"baseline", "x/s0", "y/s0"} and results["x/s0"] != results["y/s0"]
    assert main(["evaluate", "--policy", str(tmp_path / "x/s0"), str(tmp_path / "x" / ".." / "x/s0"),
                 "--episodes", "2"]) == 2
    assert "given twice" in capsys.readouterr().err
