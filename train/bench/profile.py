"""``coop-push bench --profile``: cProfile hot spots (by own time) of the PettingZoo step, the batched
core's step and its resets."""

from __future__ import annotations

import cProfile
import io
import pstats

import numpy as np

import coop_env
from coop_env import CoopPushCore

__all__ = ["profile_report"]


def profile_report(batch: int = 4096, steps: int = 20, top: int = 15) -> str:
    """cProfile (sorted by own time) of ``parallel_env.step`` under random actions with its
    resets, of ``core.step`` at ``batch``, and of ``core.reset`` of 1/20 of the batch (about what
    random actions end per step)."""
    out = io.StringIO()
    env = coop_env.parallel_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents}
            for _ in range(100)]
    for k in range(5):
        env.step(pool[k])
    core = CoopPushCore(num_envs=batch)
    core.reset(seed=0)
    a = rng.uniform(-1, 1, (batch, core.n_fingers, 2))
    core.step(a)
    ids = np.arange(0, batch, 20)
    i = [0]

    def env_step() -> None:
        env.step(pool[i[0] % len(pool)])
        i[0] += 1
        if not env.agents:
            env.reset()

    for name, fn, n in (("parallel_env.step (+ resets on done)", env_step, 200 * steps),
                        (f"core.step B={batch}", lambda: core.step(a), steps),
                        (f"core.reset of {len(ids)} of {batch} envs", lambda: core.reset(
                            env_ids=ids), steps)):
        pr = cProfile.Profile()
        pr.enable()
        for _ in range(n):
            fn()
        pr.disable()
        out.write(f"==== {name} x {n}\n")
        pstats.Stats(pr, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()
