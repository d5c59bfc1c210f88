"""PettingZoo's documented path into Stable-Baselines3: SuperSuit's ``pettingzoo_env_to_vec_env_v1`` +
``concat_vec_envs_v1(..., base_class="stable_baselines3")``, with the environment pickled into worker
processes (docs/ecosystem.md, "SuperSuit and Stable-Baselines3")."""

from __future__ import annotations

import os

import numpy as np
import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecMonitor

import coop_env

CONFIG = {"task": "hold", "max_cycles": 40}


def test_supersuit_chain_ships_the_env_to_workers_and_trains_sb3_ppo() -> None:
    env = coop_env.parallel_env(**CONFIG)
    N = len(env.possible_agents)
    # two copies of the (not yet reset) env, each pickled into its own worker process
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=2, base_class="stable_baselines3")
    try:
        workers = venv.venv.procs
        assert len(workers) == 2 and all(p.is_alive() and p.pid != os.getpid() for p in workers)
        assert venv.num_envs == 2 * N and venv.observation_space.shape == env.observation_space("finger_0").shape
        # SuperSuit's SB3 wrapper has no seed(), so PPO(seed=...) fails: seed the inner vector env (copy i: seed + i)
        set_random_seed(0)
        obs, _ = venv.venv.reset(seed=0)
        for i in range(2):  # each worker's copy steps as the original would with that seed
            own, _ = coop_env.parallel_env(**CONFIG).reset(seed=i)
            np.testing.assert_array_equal(obs[i * N:(i + 1) * N], np.stack([own[a] for a in env.possible_agents]))
        model = PPO("MlpPolicy", VecMonitor(venv), n_steps=128, batch_size=256, n_epochs=2,
                    policy_kwargs={"net_arch": [32, 32]})
        model.learn(3072)
        assert model.num_timesteps >= 3072
        episodes = list(model.ep_info_buffer)  # every finger's slot reports the team's episodes
        assert len(episodes) >= 2 * N and all(1 <= e["l"] <= CONFIG["max_cycles"] for e in episodes)
        assert all(np.isfinite(e["r"]) for e in episodes)
    finally:
        venv.close()
    assert not any(p.is_alive() for p in workers)
