"""Registry entries (Gymnasium, PettingZoo 1.27+) and TorchRL wrappers (skipped without torchrl)."""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import numpy as np
import pytest

import coop_env
from coop_env import registration

pettingzoo = pytest.importorskip("pettingzoo")
needs_registry = pytest.mark.skipif(not registration.has_pettingzoo_registry(),
                                    reason="PettingZoo < 1.27 has no registry")
CONFIG = {"task": "line", "preset": "paper", "max_cycles": 40}


def _rollout_parallel(env, seed: int, steps: int = 5) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [np.stack([obs[a] for a in env.possible_agents])]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, *_ = env.step(acts)
        out.append(np.stack([obs[a] for a in env.possible_agents]))
    return out


def test_module_entry_points_work_on_every_pettingzoo():
    """``coop_env.parallel_env`` and ``coop_push_v0`` exist whatever PettingZoo's version."""
    a = _rollout_parallel(coop_env.parallel_env(**CONFIG), seed=3)
    b = _rollout_parallel(coop_env.coop_push_v0.parallel_env(**CONFIG), seed=3)
    np.testing.assert_array_equal(np.stack(a), np.stack(b))
    aec = coop_env.coop_push_v0.env(**CONFIG)
    aec.reset(seed=3)
    assert aec.agent_selection == aec.possible_agents[0]


def test_reimport_and_reload_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.reload(registration)
        registration.register_envs()
        importlib.reload(coop_env)


@needs_registry
def test_pettingzoo_make_gives_the_same_env_as_parallel_env():
    assert registration.PETTINGZOO_ID in pettingzoo.parallel_registry
    assert registration.PETTINGZOO_ID in pettingzoo.aec_registry
    made = pettingzoo.make("parallel", "coop_push/CoopPush-v0", **CONFIG)
    assert isinstance(made, coop_env.CoopPushParallelEnv)
    assert (made.cfg.task, made.cfg.preset, made.max_cycles) == ("line", "paper", 40)
    np.testing.assert_array_equal(np.stack(_rollout_parallel(made, seed=7)),
                                  np.stack(_rollout_parallel(coop_env.parallel_env(**CONFIG), seed=7)))
    # the unversioned name resolves to the newest version, and max_cycles may be given to make()
    latest = pettingzoo.make("parallel", "coop_push/CoopPush", max_cycles=12, task="circle")
    assert latest.max_cycles == 12 and latest.cfg.task == "circle"


@needs_registry
def test_pettingzoo_make_aec_matches_env():
    made, ref = pettingzoo.make("aec", "coop_push/CoopPush-v0", **CONFIG), coop_env.env(**CONFIG)
    for e in (made, ref):
        e.reset(seed=5)
    for _ in range(2 * len(ref.possible_agents)):
        a = np.full(2, 0.3, dtype=np.float32)
        np.testing.assert_array_equal(made.observe(made.agent_selection), ref.observe(ref.agent_selection))
        made.step(a)
        ref.step(a)
    assert made.rewards == ref.rewards


@needs_registry
@pytest.mark.parametrize("bad", [{"tsak": "line"}, {"task": "spiral"}, {"f_max": -1.0}, {"max_cycles": 0}])
def test_pettingzoo_make_rejects_like_parallel_env(bad):
    with pytest.raises(ValueError) as ref:
        coop_env.parallel_env(**bad)
    for env_type in ("parallel", "aec"):
        with pytest.raises(ValueError) as got:
            pettingzoo.make(env_type, registration.PETTINGZOO_ID, **bad)
        assert str(got.value) == str(ref.value)
    key = next(iter(bad))
    assert key in str(ref.value)


@needs_registry
def test_registry_needs_import_coop_env_first():
    """PettingZoo has no plugin group: a fresh process sees the id only after ``import coop_env``."""
    code = ("import pettingzoo; before = 'coop_push/CoopPush-v0' in pettingzoo.parallel_registry; "
            "import coop_env; print(before, 'coop_push/CoopPush-v0' in pettingzoo.parallel_registry)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["False", "True"], out.stderr[-2000:]


# ------------------------------------------------------------------------------------------ TorchRL
def test_torchrl_pettingzoo_wrapper_specs():
    pytest.importorskip("torchrl")
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(coop_env.parallel_env(**CONFIG), use_mask=False, return_state=True,
                            group_map={"fingers": list(coop_env.parallel_env().possible_agents)})
    check_env_specs(env, seed=0)
    assert set(env.group_map) == {"fingers"} and "state" in env.observation_spec.keys()
    td = env.rollout(5)
    assert td["next", "fingers", "observation"].shape[:2] == (5, 3)


def test_torchrl_gym_wrapper_specs():
    pytest.importorskip("torchrl")
    import gymnasium
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    env = GymWrapper(gymnasium.make("CoopPush-v0", **CONFIG))
    check_env_specs(env, seed=0)
    assert env.rollout(5)["next", "observation"].shape[0] == 5


def test_batched_torchrl_env_specs_seed_and_partial_reset():
    pytest.importorskip("torchrl")
    import torch
    from torchrl.envs.utils import check_env_specs

    from coop_env.torchrl_env import CoopPushTorchRLEnv

    env = CoopPushTorchRLEnv(num_envs=4, **CONFIG)
    check_env_specs(env, seed=0)
    assert env.group_map == {"fingers": ["finger_0", "finger_1", "finger_2"]}
    env.set_seed(11)
    td = env.reset()
    core = coop_env.CoopPushCore(num_envs=4, **CONFIG)
    np.testing.assert_array_equal(td["fingers", "observation"].numpy(), core.reset(seed=11))
    np.testing.assert_array_equal(td["state"].numpy(), core.state())
    a = np.random.default_rng(0).uniform(-1, 1, (4, 3, 2)).astype(np.float32)
    out = env.step(td.set(("fingers", "action"), torch.as_tensor(a)))["next"]
    obs, rew, _, _, info = core.step(a.astype(np.float64))
    np.testing.assert_array_equal(out["fingers", "observation"].numpy(), obs)
    np.testing.assert_allclose(out["fingers", "reward"].numpy()[..., 0], np.repeat(rew[:, None], 3, 1), rtol=1e-6)
    np.testing.assert_allclose(out["info", "max_normal"].numpy(), info["max_normal"], rtol=1e-6)
    # "_reset" resets only the masked environments
    before = out["state"].clone()
    after = env.reset(out.set("_reset", torch.tensor([[True], [False], [False], [False]])))
    assert not torch.equal(after["state"][0], before[0]) and torch.equal(after["state"][1:], before[1:])
    with pytest.raises(ValueError, match="f_max"):
        CoopPushTorchRLEnv(num_envs=2, f_max=-1.0)
    with pytest.raises(ValueError, match="num_envs"):
        CoopPushTorchRLEnv(num_envs=0)


def test_batched_torchrl_env_refuses_a_config_that_is_not_an_env_config():
    pytest.importorskip("torchrl")
    from coop_env.torchrl_env import CoopPushTorchRLEnv

    with pytest.raises(TypeError, match=r"config must be an EnvConfig.*got dict.*\*\*config"):
        CoopPushTorchRLEnv(num_envs=2, config={"task": "line"})
    with pytest.raises(TypeError, match="got str"):
        CoopPushTorchRLEnv(num_envs=2, config="line")
    env = CoopPushTorchRLEnv(num_envs=2, config=coop_env.make_config(task="line", max_cycles=7))
    assert env.cfg.max_cycles == 7 and env.cfg.task == "line"


def test_batched_torchrl_env_episode_metrics_are_the_evaluation_metrics():
    """``("episode", m)`` at an episode's end: the RMS errors, force mean/peak, final errors,
    success and return of the episode's steps (coop_env.metrics), zeros again after a reset."""
    pytest.importorskip("torchrl")
    import torch

    from coop_env.metrics import SUCCESS_POS, SUCCESS_THETA
    from coop_env.torchrl_env import CoopPushTorchRLEnv

    env = CoopPushTorchRLEnv(num_envs=3, task="line", preset="paper", max_cycles=12, seed=4)
    td = env.reset()
    a = torch.as_tensor(np.random.default_rng(1).uniform(-1, 0, (12, 3, 3, 2)), dtype=torch.float32)
    steps = []
    for t in range(12):
        td = env.step(td.set(("fingers", "action"), a[t]))
        steps.append(td["next"])
        td = td["next"]
    info = {k: torch.stack([s["info", k] for s in steps]).double().numpy() for k in ("pos_err", "theta_err",
                                                                                    "max_normal")}
    rew = torch.stack([s["fingers", "reward"][:, 0, 0] for s in steps]).double().numpy()
    end = steps[-1]
    assert end["done"].all() and not end["terminated"].any()
    ep = {k: end["episode", k].double().numpy() for k in end["episode"].keys()}
    np.testing.assert_allclose(ep["rms_pos_err"], np.sqrt((info["pos_err"] ** 2).mean(0)), rtol=1e-5)
    np.testing.assert_allclose(ep["rms_theta_err"], np.sqrt((info["theta_err"] ** 2).mean(0)), rtol=1e-5)
    np.testing.assert_allclose(ep["mean_max_normal"], info["max_normal"].mean(0), rtol=1e-5)
    np.testing.assert_allclose(ep["peak_normal"], info["max_normal"].max(0), rtol=1e-5)
    np.testing.assert_allclose(ep["final_pos_err"], info["pos_err"][-1], rtol=1e-5)
    np.testing.assert_allclose(ep["return"], rew.sum(0), rtol=1e-4)
    np.testing.assert_array_equal(ep["length"], 12)
    success = (info["pos_err"][-1] < SUCCESS_POS) & (np.abs(info["theta_err"][-1]) < SUCCESS_THETA)
    np.testing.assert_array_equal(ep["success"], success.astype(float))
    after = env.reset(td.set("_reset", torch.tensor([[True], [True], [True]])))
    assert all((after["episode", k] == 0).all() for k in after["episode"].keys())
