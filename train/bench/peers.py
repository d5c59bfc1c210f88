"""The peer simulators, one table (:data:`PEERS`): MPE2's ``simple_spread`` against our PettingZoo env,
VMAS' ``transport`` against our batched core and vector env, measured in the same process run.

Each :class:`Peer` says how to measure it, how the table names it, and which of our figures are
divided by it (:class:`Ratio`: the key in the results' ``ratios``, and the target it must reach, if
any). ``simple_spread`` is ``simple_spread_v3`` on mpe2 <= 1.1 and ``simple_spread_v4`` on mpe2 1.2+
(the version and scenario are in the output). The peers are optional: ``pip install -e .[bench]``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from train.bench.machine import package_version
from train.bench.timing import figure, format_rate, time_rate

__all__ = ["Ratio", "Peer", "PEERS", "BENCH_INSTALL_HINT", "MPE2_SPREAD_MODULES", "mpe2_simple_spread",
           "bench_mpe2", "bench_vmas"]

BENCH_INSTALL_HINT = "pip install -e .[bench]"
#: MPE2's simple_spread modules, newest first (mpe2 1.2 renamed v3 to v4: termination on success)
MPE2_SPREAD_MODULES = ("simple_spread_v4", "simple_spread_v3")


@dataclass(frozen=True)
class Ratio:
    """``ours / peer``: the key in the results' ``ratios``, which of our figures, and its target
    (``what`` it means and the threshold it must reach; ``None``: no target)."""

    key: str
    ours: str
    what: str | None = None
    target: float | None = None


@dataclass(frozen=True)
class Peer:
    """A peer simulator: its key in the results (``peers``, ``errors``), how it is measured
    (``run(batch, seconds, seed)`` -> a figure), the unit of its rate, its row label in the table
    (from its figure and the batch), an optional detail line, and the ratios of our figures to it."""

    key: str
    run: Callable[[int, float, int], dict[str, Any]]
    unit: str
    label: Callable[[dict[str, Any] | None, int], str]
    ratios: tuple[Ratio, ...]
    detail: Callable[[dict[str, Any]], str] | None = None


def mpe2_simple_spread() -> tuple[str, Any]:
    """(module name, module) of the newest ``simple_spread_vN`` the installed mpe2 has (v4 on 1.2+,
    v3 before); ``ImportError`` when mpe2 or both modules are missing."""
    import mpe2  # mpe2: optional peer (.[bench])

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
    return figure(r, agents=len(agents), version=package_version("mpe2"), scenario=scenario)


def bench_vmas(B: int, seconds: float, seed: int = 0) -> dict[str, Any]:
    """VMAS ``transport`` on the CPU, B environments, continuous actions, random actions; done
    environments reset with ``reset_at``. Timed with torch's default intra-op threads and with
    one thread (torch's thread pool is sensitive to a shared machine); ``per_s`` is the better
    of the two, so the ratios are against the peer's best setting."""
    import torch  # vmas: optional peer (.[bench]), on torch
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
    return figure(rates[best], per_call=B, batch=B, agents=len(env.agents),
                  version=package_version("vmas"), torch_threads=best,
                  per_s_by_torch_threads={str(k): v["calls_per_s"] * B for k, v in rates.items()})


def _mpe2_label(f: dict[str, Any] | None, B: int) -> str:
    return "mpe2 " + (f"{f['version']} {f['scenario']}" if f else "simple_spread") + " (N=3)"


def _vmas_detail(f: dict[str, Any]) -> str:
    threads = ", ".join(f"{k}: {format_rate(v)}" for k, v in f["per_s_by_torch_threads"].items())
    return f"(torch threads: {threads}; best {f['torch_threads']})"


#: every peer, in the order of the results (the runs look the measuring functions up when called)
PEERS: tuple[Peer, ...] = (
    Peer("mpe2_simple_spread", lambda B, s, seed: bench_mpe2(s, seed), "steps/s", _mpe2_label,
         (Ratio("parallel_env_vs_mpe2", "parallel_env", "parallel_env steps/s / mpe2 simple_spread steps/s",
                10.0),)),
    Peer("vmas_transport", lambda B, s, seed: bench_vmas(B, s, seed), "env-steps/s",
         lambda f, B: f"vmas transport B={B} (cpu)",
         (Ratio("core_vs_vmas", "core", "core env-steps/s / VMAS transport env-steps/s (same B)", 1.0),
          Ratio("core_step_only_vs_vmas", "core_step_only"),
          Ratio("vector_env_vs_vmas", "vector_env",
                "vector env env-steps/s / VMAS transport env-steps/s (same B)", 1.0)),
         _vmas_detail),
)
