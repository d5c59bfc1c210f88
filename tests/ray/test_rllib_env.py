"""The batched RLlib env and env runner (coop_env.rllib_env): the vector env steps like separate
environments, the runner's episodes replay exactly on a fresh core, PPO trains on them."""

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

import coop_env  # noqa: E402
from coop_env import CoopPushCore, make_config  # noqa: E402
from coop_env.rllib_env import CoopPushEnvRunner, CoopPushVectorEnv, env_seed  # noqa: E402

CFG = make_config(task="line", preset="paper", max_cycles=6)


def test_vector_env_steps_like_separate_envs_with_next_step_autoreset():
    seeds = [11, 12, 13]
    venv = CoopPushVectorEnv(3, CFG, seeds=seeds)
    singles = [coop_env.parallel_env(config=CFG) for _ in seeds]
    obs, infos = venv.reset(seed=99)  # the per-env seeds win over RLlib's
    ref = [e.reset(seed=s)[0] for e, s in zip(singles, seeds)]
    agents = venv.possible_agents
    rng = np.random.default_rng(0)
    ended = [False] * 3
    for _ in range(9):
        for i in range(3):
            np.testing.assert_array_equal(np.stack([obs[i][a] for a in agents]), np.stack([ref[i][a] for a in agents]))
        acts = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in agents} for _ in range(3)]
        obs, rew, term, trunc, _ = venv.step(acts)
        for i, e in enumerate(singles):
            if ended[i]:  # next-step autoreset: this step only resets
                ref[i], _ = e.reset()
                assert rew[i] == dict.fromkeys(agents, 0.0) and not trunc[i]["__all__"]
                ended[i] = False
                continue
            ref[i], r, te, tr, _ = e.step(acts[i])
            assert rew[i] == pytest.approx({a: r[a] for a in agents})
            assert term[i]["__all__"] == any(te.values()) and trunc[i]["__all__"] == any(tr.values())
            ended[i] = term[i]["__all__"] or trunc[i]["__all__"]
    assert venv.envs[0].get_observation_space(agents[0]) == venv.single_observation_spaces[agents[0]]
    with pytest.raises(ValueError, match="seeds"):
        CoopPushVectorEnv(2, CFG, seeds=[1])
    with pytest.raises(TypeError, match="EnvConfig"):
        CoopPushVectorEnv(2, {"task": "line"})


def _ppo_config(runner_cls=CoopPushEnvRunner, num_envs=4):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    register_env("coop_push_test", lambda ctx: None)  # the batched runner builds its own env
    return (PPOConfig()
            .environment("coop_push_test", env_config={"env_config": CFG.to_dict(), "seed": 5},
                         disable_env_checking=True)
            .env_runners(num_env_runners=0, num_envs_per_env_runner=num_envs, env_runner_cls=runner_cls,
                         rollout_fragment_length=5)
            .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, episode=None, **kw: "shared")
            .training(train_batch_size_per_learner=40, minibatch_size=20, num_epochs=1)
            .rl_module(model_config={"fcnet_hiddens": [8]})
            .debugging(seed=5, log_level="ERROR"))


@pytest.fixture(scope="module")
def ray_local():
    import ray

    ray.init(address="local", num_cpus=1, include_dashboard=False, _node_ip_address="127.0.0.1",
             log_to_driver=False, logging_level="ERROR")
    yield
    ray.shutdown()


def _chunk_arrays(c, agents):
    from ray.rllib.core.columns import Columns

    n = len(c)
    obs = c.get_observations(indices=slice(0, n + 1))
    act = c.get_actions(indices=slice(0, n))
    emo = {k: c.get_extra_model_outputs(k, indices=slice(0, n)) for k in (Columns.ACTION_LOGP,
                                                                        Columns.ACTION_DIST_INPUTS)}
    return (np.stack([obs[a] for a in agents], 1), np.stack([act[a] for a in agents], 1),
            np.array(c.get_rewards(indices=slice(0, n))[agents[0]]),
            {k: np.stack([v[a] for a in agents], 1) for k, v in emo.items()})


def test_runner_episodes_replay_on_a_fresh_core_and_ppo_trains(ray_local):
    """Two samples of 4 steps on 4 envs (episodes of 6 steps): the chunks continue each other, and
    their actions replayed on a fresh core seeded as the runner's envs give their observations and
    rewards exactly; the stored log-probabilities are the module's; PPO then trains on them."""
    import torch
    from ray.rllib.core.columns import Columns

    algo = _ppo_config().build_algo()
    try:
        runner = algo.env_runner
        assert isinstance(runner, CoopPushEnvRunner) and isinstance(runner.env, CoopPushVectorEnv)
        agents, module = runner.env.possible_agents, runner.module["shared"]
        first = runner.sample(num_timesteps=16)  # 4 ongoing chunks of 4 steps, env order
        second = runner.sample(num_timesteps=16)  # 4 done chunks (steps 4-5), then 4 new ones (steps 6-7)
        assert [len(c) for c in first] == [4] * 4 and not any(c.is_done for c in first)
        assert [len(c) for c in second] == [2] * 8
        assert [c.is_truncated for c in second] == [True] * 4 + [False] * 4
        assert [c.id_ for c in second[:4]] == [c.id_ for c in first]
        assert [c.env_t_started for c in second] == [4] * 4 + [0] * 4
        core = CoopPushCore(4, config=CFG)
        core.seed_envs([env_seed(5, 0, i) for i in range(4)])
        want = [core.reset()]
        for env_chunks in (first, second[:4], second[4:]):
            arrays = [_chunk_arrays(c, agents) for c in env_chunks]
            obs = np.stack([a[0] for a in arrays], 1)  # (T + 1, B, N, D)
            act = np.stack([a[1] for a in arrays], 1)
            rew = np.stack([a[2] for a in arrays], 1)
            np.testing.assert_array_equal(obs[0], want[-1])
            for t in range(act.shape[0]):
                o, r, te, tr, info = core.step(np.clip(act[t], -1, 1).astype(np.float64), autoreset=True)
                np.testing.assert_allclose(rew[t], r, rtol=1e-6)
                last = o.copy()
                if info["reset_ids"].size:
                    last[info["reset_ids"]] = info["final_obs"]
                np.testing.assert_array_equal(obs[t + 1], last)
                want.append(o)
            for a in arrays:
                dist = module.get_exploration_action_dist_cls().from_logits(
                    torch.as_tensor(a[3][Columns.ACTION_DIST_INPUTS]))
                np.testing.assert_allclose(dist.logp(torch.as_tensor(a[1])).numpy(), a[3][Columns.ACTION_LOGP],
                                           rtol=1e-4, atol=1e-5)
        res = algo.train()
        assert res["env_runners"]["num_env_steps_sampled"] >= 40
        assert np.isfinite(res["env_runners"]["episode_return_mean"])
        assert res["env_runners"]["episode_len_mean"] == 6
    finally:
        algo.stop()


def test_runner_refuses_what_it_does_not_run(ray_local):
    from ray.rllib.connectors.env_to_module import MeanStdFilter

    cfg = _ppo_config().env_runners(env_to_module_connector=lambda env, spaces=None, device=None: MeanStdFilter())
    with pytest.raises(ValueError, match="env_to_module_connector"):
        CoopPushEnvRunner(config=cfg)
