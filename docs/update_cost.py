"""The cost of one PPO update of the default recipe: SB3's ``PPO.train`` against ``LeanPPO``'s.

Collects rollouts of ``coop-push train``'s default recipe (centralized, 128 environments x 32
steps, minibatches of 1024, 5 epochs, two 128x128 tanh networks) and times the update on each,
alternating SB3's and LeanPPO's, one torch thread. Also prints the number of floating-point
operations of the networks' matrix products per environment step, which bounds the training
rate from the update alone. Used by docs/performance.md::

    python docs/update_cost.py --updates 12
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=12, help="updates timed (half of them each way)")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    a = p.parse_args()
    import torch as th
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from coop_env import make_config
    from train.config import TrainConfig
    from train.ppo import _lean_ppo_class
    from train.sb3_vec import CoopPushVecEnv

    th.set_num_threads(a.threads)
    tc = TrainConfig(mode="centralized")
    lean = _lean_ppo_class()
    venv0 = CoopPushVecEnv(tc.n_envs, config=make_config(task="circle", preset="pressure"),
                           mode=tc.mode, seed=0)
    venv = VecNormalize(VecMonitor(venv0))
    arch = list(tc.net_arch)
    model = lean("MlpPolicy", venv, n_steps=tc.n_steps, batch_size=tc.batch_size(), n_epochs=tc.n_epochs,
                 learning_rate=tc.learning_rate, seed=0, device="cpu",
                 policy_kwargs=dict(net_arch=dict(pi=arch, vf=arch),
                                    optimizer_kwargs=dict(eps=1e-5, fused=True)))
    model._setup_learn(10**9, CallbackList([]))
    cb = CallbackList([])
    cb.init_callback(model)
    times: dict[str, list[float]] = {"sb3": [], "lean": []}
    for k in range(a.updates + 2):  # the first two (one each) warm up
        model.collect_rollouts(model.env, cb, model.rollout_buffer, tc.n_steps)
        which = "lean" if k % 2 else "sb3"
        t0 = time.perf_counter()
        (lean.train if which == "lean" else PPO.train)(model)
        if k >= 2:
            times[which].append(time.perf_counter() - t0)
    samples = tc.n_envs * tc.n_steps
    dims = [venv0.observation_space.shape[0], *arch]
    macs = sum(i * o for i, o in zip(dims, dims[1:])) * 2 + arch[-1] * (venv0.action_space.shape[0] + 1)
    flop_per_step = 3 * 2 * macs * tc.n_epochs  # forward + backward (2x), per sample and epoch
    out = {"threads": a.threads, "samples_per_update": samples,
           "ms_per_update": {k: {"median": 1e3 * float(np.median(v)), "min": 1e3 * min(v),
                                 "max": 1e3 * max(v)} for k, v in times.items()},
           "lean_over_sb3": float(np.median(times["sb3"]) / np.median(times["lean"])),
           "update_bound_env_steps_per_s": {k: samples / float(np.median(v)) for k, v in times.items()},
           "matmul_flop_per_env_step": flop_per_step,
           "gflop_per_s_in_lean_update": flop_per_step * samples / float(np.median(times["lean"])) / 1e9}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
