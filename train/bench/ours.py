"""Our benchmarks: the PettingZoo env, the batched core (with and without its resets), the Gymnasium
vector env, the baseline policy on the core, the coordination solvers, memory, and the scaling of a
step with quadrature cells, fingers and batch size.

Figures (steps per second unless stated):

- ``parallel_env``: one PettingZoo ``parallel_env()`` step (3 agents, default configuration,
  pre-generated random actions, reset when every agent is done);
- ``core``: ``CoopPushCore(num_envs=B).step`` in env-steps/s, done environments reset each step
  (``core_step_only``: the step calls of that loop alone, the resets' time left out);
  ``vector_env``: ``gymnasium.make_vec("CoopPush-v0", vectorization_mode="vector_entry_point")``
  with its own autoreset;
- ``baseline``: ``make_policy("baseline").act_batch`` + ``core.step`` on the batch (paper's wrench
  controller, eq. 34-37, and minimax force distribution, eq. 38-42);
- ``coordination``: what :func:`train.bench.coordination.benchmark` reports (decisions/s);
- ``memory``: bytes of the core's arrays per environment, and the ``tracemalloc`` growth from
  B = 64 to B = 4096 per added environment;
- ``scaling``: time per step call (of the loop with resets) against quadrature cells, fingers
  and batch size.

Rates are those of :func:`train.bench.timing.time_rate`.
"""

from __future__ import annotations

import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np

import coop_env
from baselines.policy import make_policy
from coop_env import CoopPushCore, make_config
from train.bench import coordination
from train.bench.timing import figure, time_rate

__all__ = ["QUADRATURES", "FINGERS", "BATCHES", "PARALLEL_WARM", "warm_up", "finger_contacts",
           "bench_parallel_env", "bench_core", "bench_vector_env", "bench_baseline", "bench_coordination",
           "bench_memory", "bench_scaling"]

QUADRATURES = (4, 6, 8, 12)
FINGERS = (2, 3, 4)
BATCHES = (1, 64, 1024, 4096)
#: a batch that runs the threaded (prange) kernels in the warm-up
PARALLEL_WARM = 128


def warm_up(seed: int = 0) -> None:
    """Compile (or load from the cache) the serial and the threaded step and reset kernels."""
    for b in (1, PARALLEL_WARM):
        c = CoopPushCore(num_envs=b)
        c.reset(seed=seed)
        c.step(np.zeros((b, c.n_fingers, 2)))


def finger_contacts(n: int) -> list[dict[str, float]]:
    """``n`` finger contacts on the paper triangle for the scaling table: the paper's three (eq.
    39), the first two of them for 2, and one more on the hypotenuse (edge 0) for 4."""
    base = coop_env.paper_contacts()
    if n == 2:
        return base[:2]
    if n == 3:
        return base
    if n == 4:
        return base + [{"edge": 0, "s": 0.75}]
    raise ValueError(f"n (fingers) must be 2, 3 or 4, got {n!r}")


def _config_for_fingers(n: int):
    contacts = finger_contacts(n)
    try:
        return make_config(contacts=contacts), True
    except ValueError:  # not force-closure (two pushing fingers never are)
        return make_config(contacts=contacts, require_force_closure=False), False


def _action_pool(rng: np.random.Generator, B: int, N: int, n: int = 8) -> list[np.ndarray]:
    return [rng.uniform(-1.0, 1.0, size=(B, N, 2)) for _ in range(n)]


def _core_runner(core: CoopPushCore, pool: list[np.ndarray], clock: list[float]) -> Callable[[], Any]:
    """One ``core.step`` under the next pooled actions, then ``reset`` of the envs that finished;
    adds the step's own seconds to ``clock[0]`` and the resets' to ``clock[1]``."""
    i = [0]

    def step() -> None:
        t0 = time.perf_counter()
        core.step(pool[i[0] % len(pool)])
        t1 = time.perf_counter()
        clock[0] += t1 - t0
        i[0] += 1
        if core.done.any():
            core.reset(env_ids=np.flatnonzero(core.done))
            clock[1] += time.perf_counter() - t1

    return step


def bench_parallel_env(seconds: float, seed: int = 0) -> dict[str, Any]:
    """One PettingZoo ``parallel_env()`` step (default configuration), random actions."""
    env = coop_env.parallel_env()
    env.reset(seed=seed)
    agents = list(env.possible_agents)
    for a in agents:
        env.action_space(a).seed(seed + agents.index(a))
    pool = [{a: env.action_space(a).sample() for a in agents} for _ in range(1000)]
    i = [0]
    resets = [0]

    def step() -> None:
        env.step(pool[i[0] % 1000])
        i[0] += 1
        if not env.agents:
            env.reset()
            resets[0] += 1

    r = time_rate(step, seconds, warmup=5)
    env.close()
    return figure(r, agents=len(agents), episodes_reset=resets[0])


def bench_core(B: int, seconds: float, seed: int = 0, **config: Any) -> dict[str, Any]:
    """``CoopPushCore(num_envs=B, **config).step`` under random actions, done envs reset after
    each step: env-steps/s of the loop (``per_s``), and ``step_only`` the same figure for the
    step calls alone (the time of the resets left out) over the same timed calls."""
    core = CoopPushCore(num_envs=B, **config)
    core.reset(seed=seed)
    pool = _action_pool(np.random.default_rng(seed), B, core.n_fingers)
    clock = [0.0, 0.0]
    fn = _core_runner(core, pool, clock)
    for _ in range(2):  # warm-up outside the clock
        fn()
    clock[:] = [0.0, 0.0]
    r = time_rate(fn, seconds, warmup=0)
    total = clock[0] + clock[1]
    step_only = {"calls_per_s": r["calls"] / clock[0], "calls": r["calls"]}  # over all timed calls: no median
    extra = dict(batch=B, cells=core.quad.n_cells, fingers=core.n_fingers, substeps=core.cfg.n_substeps,
                 mean_newton_iters=float(core.newton_iters.mean()))
    return figure(r, per_call=B, reset_share=clock[1] / total, **extra,
                   step_only=figure(step_only, per_call=B, **extra))


def bench_vector_env(B: int, seconds: float, seed: int = 0) -> dict[str, Any]:
    """``gymnasium.make_vec("CoopPush-v0", num_envs=B, vectorization_mode="vector_entry_point")``."""
    env = gymnasium.make_vec("CoopPush-v0", num_envs=B, vectorization_mode="vector_entry_point")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    pool = [env.action_space.sample() for _ in range(8)]
    i = [0]

    def step() -> None:
        env.step(pool[i[0] % len(pool)])
        i[0] += 1

    r = time_rate(step, seconds)
    out = figure(r, per_call=B, batch=B, type=type(env.unwrapped).__name__)
    env.close()
    return out


def bench_baseline(B: int, seconds: float, seed: int = 0) -> dict[str, Any]:
    """The baseline policy (``act_batch``) + ``core.step`` on a batch of B, reset on done."""
    core = CoopPushCore(num_envs=B)
    obs = [core.reset(seed=seed)]
    policy = make_policy("baseline", core.cfg, num_envs=B)
    policy.reset()

    def step() -> None:
        a = policy.act_batch(obs[0], core.state())
        obs[0] = core.step(a)[0]
        if core.done.any():
            ids = np.flatnonzero(core.done)
            obs[0] = core.reset(env_ids=ids)
            policy.reset(env_ids=ids)

    r = time_rate(step, seconds)
    return figure(r, per_call=B, batch=B)


def bench_coordination(n: int, seed: int = 0, quick: bool = False) -> dict[str, Any]:
    """:func:`train.bench.coordination.benchmark`: minimax force distribution (eq. 37-42)
    decisions/s, fast solver batched (B = n) and one at a time, and the cvxpy reference."""
    kw = {"n_single": 100, "n_cvxpy": 10} if quick else {}
    return {k: (float(v) if isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
                else v) for k, v in coordination.benchmark(n, seed, **kw).items()}


def _array_bytes(obj: Any, seen: set[int] | None = None, depth: int = 0) -> int:
    """Bytes of the numpy arrays reachable from ``obj``'s attributes (lists, dicts, dataclasses)."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 4:
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return obj.nbytes if obj.base is None or id(obj.base) not in seen else 0
    if isinstance(obj, (list, tuple)):
        return sum(_array_bytes(x, seen, depth + 1) for x in obj)
    if isinstance(obj, dict):
        return sum(_array_bytes(x, seen, depth + 1) for x in obj.values())
    d = getattr(obj, "__dict__", None)
    if d is not None and not isinstance(obj, np.random.Generator):
        return sum(_array_bytes(x, seen, depth + 1) for x in d.values())
    return 0


def bench_memory(big: int = 4096, small: int = 64, seed: int = 0) -> dict[str, Any]:
    """Memory per environment of the batched core: its arrays' bytes / B at ``big``, and the
    ``tracemalloc`` growth (construction + reset, then one step's transient peak) from ``small``
    to ``big`` environments divided by the added environments."""
    out: dict[str, Any] = {}
    traced, peaks = {}, {}
    for B in (small, big):
        tracemalloc.start()
        core = CoopPushCore(num_envs=B)
        core.reset(seed=seed)
        traced[B] = tracemalloc.get_traced_memory()[0]
        a = np.zeros((B, core.n_fingers, 2))
        tracemalloc.reset_peak()
        before = tracemalloc.get_traced_memory()[0]
        res = core.step(a)
        peaks[B] = tracemalloc.get_traced_memory()[1] - before
        del res
        tracemalloc.stop()
        if B == big:
            arr = _array_bytes(core)
            out["array_bytes_total"] = arr
            out["array_bytes_per_env"] = arr / B
        del core
    out["tracemalloc_bytes_per_env"] = (traced[big] - traced[small]) / (big - small)
    out["step_transient_bytes_per_env"] = (peaks[big] - peaks[small]) / (big - small)
    out["batch"] = big
    return out


def bench_scaling(B: int, seconds: float, quick: bool = False) -> dict[str, list[dict[str, Any]]]:
    """Time per step against quadrature cells (at B), fingers (at B) and batch size."""
    out: dict[str, list[dict[str, Any]]] = {"quadrature": [], "fingers": [], "batch": []}
    for q in QUADRATURES:
        f = bench_core(B, seconds, quadrature=q)["step_only"]
        out["quadrature"].append({"quadrature": q, **f})
    for n in FINGERS:
        cfg, closure = _config_for_fingers(n)
        f = bench_core(B, seconds, config=cfg)["step_only"]
        out["fingers"].append({"fingers": n, "force_closure": closure, **f})
    for b in BATCHES if not quick else tuple(x for x in BATCHES if x <= max(B, 64)):
        f = bench_core(b, seconds)["step_only"]
        out["batch"].append({"batch_size": b, **f})
    return out
