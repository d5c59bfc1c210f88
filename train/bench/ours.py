"""``coop-push bench``: throughput of the environment, the batched core, the baseline policy and the
coordination solver, optionally side by side with the peers MPE2 (``simple_spread``: ``simple_spread_v3``
on mpe2 <= 1.1, ``simple_spread_v4`` on mpe2 1.2+; the version and scenario are in the output) and
VMAS (``transport``) in the same process run.

Figures (steps per second unless stated):

- ``parallel_env``: one PettingZoo ``parallel_env()`` step (3 agents, default configuration,
  pre-generated random actions, reset when every agent is done);
- ``core``: ``CoopPushCore(num_envs=B).step`` in env-steps/s, done environments reset each step
  (``core_step_only``: the step calls of that loop alone, the resets' time left out);
  ``vector_env``: ``gymnasium.make_vec("CoopPush-v0", vectorization_mode="vector_entry_point")``
  with its own autoreset;
- ``baseline``: ``make_policy("baseline").act_batch`` + ``core.step`` on the batch (paper's wrench
  controller, eq. 34-37, and minimax force distribution, eq. 38-42);
- ``coordination``: whatever ``train.bench_coordination.benchmark(n, seed)`` reports (decisions/s);
- ``memory``: bytes of the core's arrays per environment, and the ``tracemalloc`` growth from
  B = 64 to B = 4096 per added environment;
- ``scaling``: time per step call (of the loop with resets) against quadrature cells, fingers
  and batch size.

Every rate is the best of three timed chunks (the ``timeit`` convention: on a shared machine the
fastest chunk is the least disturbed one) after a warm-up that compiles the numba kernels; each
chunk runs for ``--seconds / 3`` (``--quick``: 0.1 s figures for tests).
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import importlib
import inspect
import io
import json
import math
import os
import platform
import pstats
import sys
import time
import tracemalloc
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

import coop_env
from coop_env import CoopPushCore, make_config

#: the performance targets: figure -> (description, threshold); met when value >= threshold
TARGETS: dict[str, tuple[str, float]] = {
    "parallel_env_vs_mpe2": ("parallel_env steps/s / mpe2 simple_spread steps/s", 10.0),
    "core_vs_vmas": ("core env-steps/s / VMAS transport env-steps/s (same B)", 1.0),
    "vector_env_vs_vmas": ("vector env env-steps/s / VMAS transport env-steps/s (same B)", 1.0),
    "baseline_env_steps_per_s": ("baseline policy + core env-steps/s at B", 20_000.0),
    "coordination_batched_per_s": ("fast coordination solver decisions/s, batched", 50_000.0),
    "coordination_vs_cvxpy": ("fast solver (batched) / cvxpy decisions/s", 100.0),
}

QUADRATURES = (4, 6, 8, 12)
FINGERS = (2, 3, 4)
BATCHES = (1, 64, 1024, 4096)
CHUNKS = 3
PARALLEL_WARM = 128
BENCH_INSTALL_HINT = "pip install -e .[bench]"
#: MPE2's simple_spread modules, newest first (mpe2 1.2 renamed v3 to v4: termination on success)
MPE2_SPREAD_MODULES = ("simple_spread_v4", "simple_spread_v3")

__all__ = ["add_arguments", "run", "run_benchmarks", "time_rate", "finger_contacts"]


# ----------------------------------------------------------------------------- timing helpers
def time_rate(fn: Callable[[], Any], seconds: float, warmup: int = 2) -> dict[str, float]:
    """Call ``fn`` ``warmup`` times, then in ``CHUNKS`` chunks of ``seconds / CHUNKS`` each (at
    least 2 calls per chunk). Returns ``calls_per_s`` (best chunk), ``median_calls_per_s``,
    ``calls`` (total timed) and ``seconds`` (total timed)."""
    for _ in range(warmup):
        fn()
    rates, calls, total = [], 0, 0.0
    chunk = seconds / CHUNKS
    for _ in range(CHUNKS):
        n = 0
        t0 = time.perf_counter()
        while True:
            fn()
            n += 1
            el = time.perf_counter() - t0
            if el >= chunk and n >= 2:
                break
        rates.append(n / el)
        calls += n
        total += el
    return {"calls_per_s": max(rates), "median_calls_per_s": float(np.median(rates)),
            "calls": calls, "seconds": total}


def _figure(r: dict[str, float], per_call: int = 1, **extra: Any) -> dict[str, Any]:
    """Rate dict -> figure: ``per_s`` (items/s, items = ``per_call`` per call), ``ms_per_call``."""
    med = r.get("median_calls_per_s")
    return {"per_s": r["calls_per_s"] * per_call, "median_per_s": None if med is None else med * per_call,
            "ms_per_call": 1e3 / r["calls_per_s"], "calls": r["calls"], **extra}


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


# ----------------------------------------------------------------------------- ours
def _parallel_env_factory() -> Callable[..., Any]:
    fn = getattr(coop_env, "parallel_env", None)
    if fn is None:
        fn = importlib.import_module("coop_env.parallel").parallel_env
    return fn


def bench_parallel_env(seconds: float, seed: int = 0) -> dict[str, Any]:
    """One PettingZoo ``parallel_env()`` step (default configuration), random actions."""
    env = _parallel_env_factory()()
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
    return _figure(r, agents=len(agents), episodes_reset=resets[0])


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
    return _figure(r, per_call=B, reset_share=clock[1] / total, **extra,
                   step_only=_figure(step_only, per_call=B, **extra))


def bench_vector_env(B: int, seconds: float, seed: int = 0) -> dict[str, Any]:
    """``gymnasium.make_vec("CoopPush-v0", num_envs=B, vectorization_mode="vector_entry_point")``."""
    import gymnasium

    env = gymnasium.make_vec("CoopPush-v0", num_envs=B, vectorization_mode="vector_entry_point")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    pool = [env.action_space.sample() for _ in range(8)]
    i = [0]

    def step() -> None:
        env.step(pool[i[0] % len(pool)])
        i[0] += 1

    r = time_rate(step, seconds)
    out = _figure(r, per_call=B, batch=B, type=type(env.unwrapped).__name__)
    env.close()
    return out


def bench_baseline(B: int, seconds: float, seed: int = 0) -> dict[str, Any]:
    """The baseline policy (``act_batch``) + ``core.step`` on a batch of B, reset on done."""
    from baselines.policy import make_policy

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
    return _figure(r, per_call=B, batch=B)


def bench_coordination(n: int, seed: int = 0, quick: bool = False) -> dict[str, Any]:
    """``train.bench_coordination.benchmark(n, seed)``: minimax force distribution (eq. 37-42)
    decisions/s, fast solver batched (B = n) and one at a time, and the cvxpy reference."""
    mod = importlib.import_module("train.bench.coordination")
    fn = getattr(mod, "benchmark", None)
    if fn is None:
        raise ImportError("train.bench_coordination has no benchmark(n, seed)")
    kw: dict[str, int] = {}
    if quick:
        params = inspect.signature(fn).parameters
        kw = {k: v for k, v in (("n_single", 100), ("n_cvxpy", 10)) if k in params}
    return {k: (float(v) if isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
                else v) for k, v in dict(fn(n, seed, **kw)).items()}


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


# ----------------------------------------------------------------------------- peers
def mpe2_simple_spread() -> tuple[str, Any]:
    """(module name, module) of the newest ``simple_spread_vN`` the installed mpe2 has (v4 on 1.2+,
    v3 before); ``ImportError`` when mpe2 or both modules are missing."""
    import mpe2

    for name in MPE2_SPREAD_MODULES:
        try:
            return name, importlib.import_module(f"mpe2.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"mpe2.{name}":
                raise
    raise ImportError(f"mpe2 {getattr(mpe2, '__version__', '?')} has none of {MPE2_SPREAD_MODULES}")


def bench_mpe2(seconds: float, seed: int = 0) -> dict[str, Any]:
    """MPE2 ``simple_spread_vN.parallel_env(N=3, continuous_actions=True)`` steps/s, vN = v4 on mpe2
    1.2+ and v3 before (defaults otherwise: max_cycles=25, so it resets every 25 steps, as ours does
    on done)."""
    scenario, module = mpe2_simple_spread()
    env = module.parallel_env(N=3, continuous_actions=True)
    env.reset(seed=seed)
    agents = list(env.possible_agents)
    for k, a in enumerate(agents):
        env.action_space(a).seed(seed + k)
    pool = [{a: env.action_space(a).sample() for a in agents} for _ in range(1000)]
    i = [0]

    def step() -> None:
        env.step(pool[i[0] % 1000])
        i[0] += 1
        if not env.agents:
            env.reset()

    r = time_rate(step, seconds, warmup=5)
    env.close()
    return _figure(r, agents=len(agents), version=_version("mpe2"), scenario=scenario)


def bench_vmas(B: int, seconds: float, seed: int = 0) -> dict[str, Any]:
    """VMAS ``transport`` on the CPU, B environments, continuous actions, random actions; done
    environments reset with ``reset_at``. Timed with torch's default intra-op threads and with
    one thread (torch's thread pool is sensitive to a shared machine); ``per_s`` is the better
    of the two, so the ratios are against the peer's best setting."""
    import torch
    import vmas

    env = vmas.make_env("transport", num_envs=B, device="cpu", continuous_actions=True, seed=seed)
    env.reset()
    gen = torch.Generator().manual_seed(seed)
    pool = []
    for _ in range(8):
        acts = []
        for ag in env.agents:
            u = float(ag.u_range) if hasattr(ag, "u_range") else 1.0
            acts.append((torch.rand(B, env.get_agent_action_size(ag), generator=gen) * 2 - 1) * u)
        pool.append(acts)
    i = [0]

    def step() -> None:
        _, _, done, _ = env.step(pool[i[0] % len(pool)])
        i[0] += 1
        if bool(done.any()):
            for j in torch.nonzero(done).flatten().tolist():
                env.reset_at(j)

    default_threads = torch.get_num_threads()
    rates = {}
    try:
        for threads in dict.fromkeys((default_threads, 1)):
            torch.set_num_threads(threads)
            with torch.no_grad():
                rates[threads] = time_rate(step, seconds)
    finally:
        torch.set_num_threads(default_threads)
    best = max(rates, key=lambda k: rates[k]["calls_per_s"])
    return _figure(rates[best], per_call=B, batch=B, agents=len(env.agents),
                   version=_version("vmas"), torch_threads=best,
                   per_s_by_torch_threads={str(k): v["calls_per_s"] * B for k, v in rates.items()})


# ----------------------------------------------------------------------------- driver
def _version(dist: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(dist)
    except Exception:  # noqa: BLE001 - metadata may be missing
        return None


def machine_info() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numba

    return {"cpus": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "platform": platform.platform(), "numpy": np.__version__, "numba": numba.__version__,
            "numba_threads": numba.get_num_threads(), "coop_push": coop_env.__version__,
            "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}


def _try(errors: dict[str, str], name: str, fn: Callable[[], Any]) -> Any:
    try:
        return fn()
    except ImportError as exc:
        errors[name] = f"not available: {exc}"
    except Exception as exc:  # noqa: BLE001 - a failing figure must not hide the others
        errors[name] = f"{type(exc).__name__}: {exc}"
    return None


def _log(verbose: bool, msg: str) -> None:
    if verbose:
        print(msg, file=sys.stderr, flush=True)


def _coord_rates(c: dict[str, Any] | None) -> tuple[float | None, float | None]:
    """(batched decisions/s, cvxpy decisions/s) of ``train.bench_coordination.benchmark``."""
    if not c:
        return None, None
    return c.get("fast_batched_per_s"), c.get("cvxpy_per_s")


def run_benchmarks(batch: int = 4096, seconds: float = 1.0, peers: bool = False,
                   quick: bool = False, verbose: bool = False, seed: int = 0) -> dict[str, Any]:
    """Run every figure (and the peers if ``peers``) and return one JSON-able dict."""
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ValueError(f"batch must be a positive int, got {batch!r}")
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a positive number, got {seconds!r}")
    errors: dict[str, str] = {}
    ours: dict[str, Any] = {}
    t_start = time.perf_counter()
    _log(verbose, "warming up numba kernels ...")
    for b in (1, PARALLEL_WARM):  # serial and parallel (prange) kernels
        c = CoopPushCore(num_envs=b)
        c.reset(seed=seed)
        c.step(np.zeros((b, c.n_fingers, 2)))

    _log(verbose, "parallel_env ...")
    ours["parallel_env"] = _try(errors, "parallel_env", lambda: bench_parallel_env(seconds, seed))
    _log(verbose, f"core B={batch} ...")
    ours["core"] = _try(errors, "core", lambda: bench_core(batch, seconds, seed))
    ours["core_step_only"] = None if ours["core"] is None else ours["core"].pop("step_only")
    _log(verbose, "vector env ...")
    ours["vector_env"] = _try(errors, "vector_env", lambda: bench_vector_env(batch, seconds, seed))
    _log(verbose, "baseline policy ...")
    ours["baseline"] = _try(errors, "baseline", lambda: bench_baseline(batch, seconds, seed))
    _log(verbose, "coordination ...")
    ours["coordination"] = _try(errors, "coordination",
                                lambda: bench_coordination(batch, seed, quick))
    _log(verbose, "memory ...")
    ours["memory"] = _try(errors, "memory",
                          lambda: bench_memory(max(batch, 128), min(64, max(batch, 128) // 2)))
    _log(verbose, "scaling ...")
    ours["scaling"] = _try(errors, "scaling", lambda: bench_scaling(batch, seconds, quick))

    peer: dict[str, Any] = {}
    if peers:
        _log(verbose, "peer mpe2 simple_spread ...")
        peer["mpe2_simple_spread"] = _try(errors, "mpe2_simple_spread",
                                          lambda: bench_mpe2(seconds, seed))
        _log(verbose, f"peer vmas transport B={batch} ...")
        peer["vmas_transport"] = _try(errors, "vmas_transport",
                                      lambda: bench_vmas(batch, seconds, seed))
        for k in ("mpe2_simple_spread", "vmas_transport"):
            if k in errors and errors[k].startswith("not available"):
                errors[k] += f" (install the peers with `{BENCH_INSTALL_HINT}`)"

    def rate(d: dict[str, Any] | None) -> float | None:
        return None if d is None else d["per_s"]

    ratios: dict[str, float | None] = {}
    mpe, vm = rate(peer.get("mpe2_simple_spread")), rate(peer.get("vmas_transport"))
    pe, co, ve = rate(ours["parallel_env"]), rate(ours["core"]), rate(ours["vector_env"])
    if peers:
        ratios["parallel_env_vs_mpe2"] = pe / mpe if pe and mpe else None
        ratios["core_vs_vmas"] = co / vm if co and vm else None
        so = rate(ours["core_step_only"])
        ratios["core_step_only_vs_vmas"] = so / vm if so and vm else None
        ratios["vector_env_vs_vmas"] = ve / vm if ve and vm else None
    batched, cvx = _coord_rates(ours["coordination"])
    ratios["coordination_vs_cvxpy"] = batched / cvx if batched and cvx else None
    values = dict(ratios)
    values["baseline_env_steps_per_s"] = rate(ours["baseline"])
    values["coordination_batched_per_s"] = batched
    targets = {k: {"what": what, "target": thr, "value": values.get(k),
                   "met": None if values.get(k) is None else bool(values[k] >= thr)}
               for k, (what, thr) in TARGETS.items() if k in values}
    return {"command": "coop-push bench", "machine": machine_info(),
            "settings": {"batch": batch, "seconds": seconds, "quick": quick, "peers": peers,
                         "chunks": CHUNKS, "seed": seed},
            "ours": ours, "peers": peer, "ratios": ratios, "targets": targets, "errors": errors,
            "wall_seconds": time.perf_counter() - t_start}


# ----------------------------------------------------------------------------- output
def _fmt(x: float | None, unit: str = "") -> str:
    if x is None:
        return "n/a"
    if x >= 1e6:
        s = f"{x / 1e6:.2f}M"
    elif x >= 1e4:
        s = f"{x / 1e3:.1f}k"
    elif x >= 100:
        s = f"{x:.0f}"
    else:
        s = f"{x:.3g}"
    return s + unit


def format_table(res: dict[str, Any]) -> str:
    """Human-readable report of :func:`run_benchmarks`' result."""
    m, s = res["machine"], res["settings"]
    B = s["batch"]
    lines = [f"coop-push bench  (B={B}, {s['seconds']} s per figure, best of {s['chunks']} chunks)",
             f"machine: {m['cpus']} CPUs, {m['cpu']}; python {m['python']}, numpy {m['numpy']}, "
             f"numba {m['numba']} ({m['numba_threads']} threads); load average "
             f"{_fmt(m['load_average_1min'])} at start", ""]
    o, p = res["ours"], res["peers"]

    def row(name: str, d: dict[str, Any] | None, unit: str, key: str | None = None) -> None:
        if d is None:
            err = res["errors"].get(key or name, "")
            lines.append(f"  {name:<34} {'n/a':>10}   {err}")
        else:
            lines.append(f"  {name:<34} {_fmt(d['per_s']):>10} {unit:<14} "
                         f"({d['ms_per_call']:.3f} ms/call)")

    lines.append("ours")
    row("parallel_env step (3 agents)", o.get("parallel_env"), "steps/s", "parallel_env")
    row(f"core.step B={B} (+resets)", o.get("core"), "env-steps/s", "core")
    row(f"core.step B={B} (step calls only)", o.get("core_step_only"), "env-steps/s", "core")
    row(f"vector env B={B}", o.get("vector_env"), "env-steps/s", "vector_env")
    row(f"baseline policy + core B={B}", o.get("baseline"), "env-steps/s", "baseline")
    c = o.get("coordination")
    if c is None:
        lines.append(f"  {'coordination':<34} {'n/a':>10}   {res['errors'].get('coordination', '')}")
    else:
        for k, v in c.items():
            if isinstance(v, float) and (k.endswith("_per_s") or k.startswith("ratio")):
                unit = "decisions/s" if k.endswith("_per_s") else "x"
                lines.append(f"  {'coordination ' + k:<34} {_fmt(v):>10} {unit}")
    mem = o.get("memory")
    if mem is not None:
        lines.append(f"  {'memory: arrays per env':<34} {mem['array_bytes_per_env']:>10.0f} bytes")
        lines.append(f"  {'memory: tracemalloc per env':<34} "
                     f"{mem['tracemalloc_bytes_per_env']:>10.0f} bytes")
        lines.append(f"  {'memory: step transients per env':<34} "
                     f"{mem['step_transient_bytes_per_env']:>10.0f} bytes")
    if p:
        lines += ["", "peers"]
        mp = p.get("mpe2_simple_spread")
        row("mpe2 " + (f"{mp['version']} {mp['scenario']}" if mp else "simple_spread") + " (N=3)", mp,
            "steps/s", "mpe2_simple_spread")
        row(f"vmas transport B={B} (cpu)", p.get("vmas_transport"), "env-steps/s", "vmas_transport")
        vm = p.get("vmas_transport")
        if vm is not None:
            lines.append("    (torch threads: " + ", ".join(
                f"{k}: {_fmt(v)}" for k, v in vm["per_s_by_torch_threads"].items())
                + f"; best {vm['torch_threads']})")
    sc = o.get("scaling")
    if sc:
        lines += ["", "scaling (core.step calls of the loop with resets)",
                  f"  {'what':<22} {'cells':>6} {'fingers':>8} {'B':>6} {'ms/step':>10} "
                  f"{'us/env-step':>12} {'env-steps/s':>12}"]
        for kind, key in (("quadrature", "quadrature"), ("fingers", "fingers"),
                          ("batch", "batch_size")):
            for r in sc[kind]:
                lines.append(f"  {kind + '=' + str(r[key]):<22} {r['cells']:>6} {r['fingers']:>8} "
                             f"{r['batch']:>6} {r['ms_per_call']:>10.3f} "
                             f"{1e6 / r['per_s']:>12.3f} {_fmt(r['per_s']):>12}")
    if res["ratios"]:
        lines += ["", "ratios (ours / peer)"]
        lines += [f"  {k:<34} {'n/a' if v is None else format(v, '.3g'):>10}"
                  for k, v in res["ratios"].items()]
    lines += ["", "targets"]
    for t in res["targets"].values():
        mark = "n/a" if t["met"] is None else ("MET" if t["met"] else "not met")
        val = "n/a" if t["value"] is None else f"{t['value']:.3g}"
        lines.append(f"  {t['what']:<62} {val:>9} (>= {t['target']:g}) {mark}")
    if res["errors"]:
        lines += ["", "not measured"]
        lines += [f"  {k}: {v}" for k, v in res["errors"].items()]
    lines.append(f"\n(wall time {res['wall_seconds']:.1f} s)")
    return "\n".join(lines)


def profile_report(batch: int = 4096, steps: int = 20, top: int = 15) -> str:
    """cProfile (sorted by own time) of ``parallel_env.step`` under random actions with its
    resets, of ``core.step`` at ``batch``, and of ``core.reset`` of 1/20 of the batch (about what
    random actions end per step)."""
    out = io.StringIO()
    env = _parallel_env_factory()()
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


# ----------------------------------------------------------------------------- CLI
@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Send file descriptor 1 to 2 meanwhile (solver banners printed by C code, e.g. HiGHS'
    copyright line, would otherwise corrupt the ``--json`` output)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--peers", action="store_true",
                        help=f"also measure mpe2 simple_spread (v3 or v4) and VMAS transport "
                             f"(`{BENCH_INSTALL_HINT}`)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true",
                        help="tiny run for tests: 0.1 s per figure, B=256 unless --batch is given")
    parser.add_argument("--batch", type=int, default=None, help="batch size B (default 4096)")
    parser.add_argument("--seconds", type=float, default=None,
                        help="timed seconds per figure (default 1.0; --quick 0.1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of envs and random actions")
    parser.add_argument("--profile", action="store_true",
                        help="print cProfile hot spots of parallel_env.step, core.step and core.reset "
                             "instead")
    from train.bench.training import add_train_bench_arguments  # the --train section

    add_train_bench_arguments(parser)


def run(args: argparse.Namespace) -> int:
    if getattr(args, "train", False):  # training throughput and time to the planner's tracking
        from train.bench.training import run_train_cmd

        return run_train_cmd(args)
    batch = args.batch if args.batch is not None else (256 if args.quick else 4096)
    seconds = args.seconds if args.seconds is not None else (0.1 if args.quick else 1.0)
    if batch < 1:
        print(f"coop-push bench: --batch must be a positive int, got {batch}", file=sys.stderr)
        return 2
    if not (math.isfinite(seconds) and seconds > 0):
        print(f"coop-push bench: --seconds must be positive, got {seconds}", file=sys.stderr)
        return 2
    if args.profile:
        print(profile_report(batch))
        return 0
    with _stdout_to_stderr():
        res = run_benchmarks(batch=batch, seconds=seconds, peers=args.peers, quick=args.quick,
                             verbose=True, seed=args.seed)
    if args.json:
        print(json.dumps(res, indent=1, default=float))
    else:
        print(format_table(res))
    return 0
