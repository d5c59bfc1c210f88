"""The cost of one PPO update of the default recipe, and what it bounds.

Collects rollouts of ``coop-push train``'s default recipe (centralized, 128 environments x 32
steps, minibatches of 1024, 5 epochs, two 128x128 tanh networks) and times SB3's update
(``PPO.train``) on each. Prints the env-steps/s the update alone allows, the floating-point
operations of the networks' matrix products per environment step, the rate the update reaches,
and the rate of one bare 1024x128x128 matrix product on this machine for comparison. Used by
docs/performance.md::

    python docs/update_cost.py --updates 12
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=12, help="updates timed")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    a = p.parse_args()
    import torch as th
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from coop_env import make_config
    from train.config.settings import TrainConfig
    from train.learners.sb3.lean_ppo import LeanPPO
    from train.learners.sb3.vec_env import CoopPushVecEnv

    th.set_num_threads(a.threads)
    tc = TrainConfig(mode="centralized")
    venv0 = CoopPushVecEnv(tc.n_envs, config=make_config(task="circle", preset="pressure"),
                           mode=tc.mode, seed=0)
    venv = VecNormalize(VecMonitor(venv0))
    arch = list(tc.net_arch)
    model = LeanPPO("MlpPolicy", venv, n_steps=tc.n_steps, batch_size=tc.batch_size(), n_epochs=tc.n_epochs,
                 learning_rate=tc.learning_rate, seed=0, device="cpu",
                 policy_kwargs=dict(net_arch=dict(pi=arch, vf=arch),
                                    optimizer_kwargs=dict(eps=1e-5, fused=True)))
    model._setup_learn(10**9, CallbackList([]))
    cb = CallbackList([])
    cb.init_callback(model)
    times: list[float] = []
    for k in range(a.updates + 1):  # the first update warms up
        model.collect_rollouts(model.env, cb, model.rollout_buffer, tc.n_steps)
        t0 = time.perf_counter()
        model.train()
        if k:
            times.append(time.perf_counter() - t0)
    samples = tc.n_envs * tc.n_steps
    dims = [venv0.observation_space.shape[0], *arch]
    macs = sum(i * o for i, o in zip(dims, dims[1:])) * 2 + arch[-1] * (venv0.action_space.shape[0] + 1)
    flop_per_step = 3 * 2 * macs * tc.n_epochs  # forward + backward (2x), per sample and epoch
    t_upd = float(np.median(times))
    x, w = th.randn(tc.batch_size(), arch[0]), th.randn(arch[0], arch[1])
    for _ in range(50):
        x @ w
    t0 = time.perf_counter()
    for _ in range(1000):
        x @ w
    t_mm = (time.perf_counter() - t0) / 1000
    out = {"threads": a.threads, "samples_per_update": samples,
           "ms_per_update": {"median": 1e3 * t_upd, "min": 1e3 * min(times), "max": 1e3 * max(times)},
           "update_bound_env_steps_per_s": samples / t_upd,
           "matmul_flop_per_env_step": flop_per_step,
           "update_gflop_per_s": flop_per_step * samples / t_upd / 1e9,
           "bare_matmul_gflop_per_s": 2 * x.shape[0] * w.shape[0] * w.shape[1] / t_mm / 1e9}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
