"""The cost of one PPO update of the default recipe, where its time goes, and what bounds it.

Collects rollouts of ``coop-push train``'s default recipe (centralized unless ``--mode``, 128
environments x 32 steps, minibatches of 1024, 5 epochs, two 128x128 tanh networks, fused Adam) and
runs on each, one after the other on the same data, SB3's own update (``PPO.train``) and LeanPPO's
(``train/learners/sb3/fast_update.py``: the same loss, minibatches and optimizer, written out;
its products through numpy's BLAS).
Prints one JSON object:

- ``paths.<sb3|fast>.ms_per_update``: median [min, max] wall time of an update, and its CPU time
  (this thread's, which other processes on a shared machine disturb less); the env-steps/s the
  updates alone allow; the effective GFLOP/s (the matrix products' flops, forward + backward
  counted as 3x the forward pass, over the wall time, and over the CPU time);
- ``paths.<path>.phases``: the share of each phase (separate timed runs with every phase's
  functions wrapped in timers; exclusive times on the thread's CPU clock with one torch thread,
  on the wall clock otherwise): SB3's minibatch sampling (``RolloutBuffer.get``), the MLPs'
  forward pass, the features and ``torch.distributions`` objects, autograd's backward pass,
  gradient clipping, the optimizer, the ``.item()`` reads, and the loss arithmetic and loop's
  Python left over; the fast path's gathers, matrix products, tanh, the compiled heads-and-loss
  pass, bias sums and tanh derivatives;
- ``bare_gemm``: the same matrix products (every forward and backward product of one minibatch,
  the input gradient of the first layers left out as both paths skip it) as bare float32 GEMMs
  on hot data, and one 1024x128x128 product, with torch's BLAS (``torch.mm``: SB3's path) and
  numpy's (``np.matmul``: the fast path's), the two in turn, on the thread's CPU clock with one
  torch thread: the rate each library allows for these shapes, the reference of the
  ``fraction_of_bare_gemm`` of the path that uses it.

Used by docs/performance.md::

    python docs/update_cost.py --updates 12
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np


class Phases:
    """Exclusive time per phase of wrapped functions (a call's nested wrapped calls are taken out)."""

    def __init__(self, clock: Callable[[], float]):
        self.clock, self.seconds, self._stack = clock, defaultdict(float), []
        self._undo: list[Callable[[], None]] = []

    def _timed(self, f: Callable, phase: str) -> Callable:
        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = self.clock()
            self._stack.append(0.0)
            try:
                return f(*args, **kwargs)
            finally:
                dt = self.clock() - t0
                self.seconds[phase] += dt - self._stack.pop()
                if self._stack:
                    self._stack[-1] += dt
        return timed

    def wrap(self, obj: Any, name: str, phase: str) -> None:
        """Replace ``obj.name`` (a module's function, a class's or an instance's method) by a timed
        call of it until :meth:`undo`."""
        self._replace(obj, name, self._timed(getattr(obj, name), phase))

    def wrap_generator(self, obj: Any, name: str, phase: str) -> None:
        """Time every ``next()`` of the generator ``obj.name(...)`` returns."""
        f = getattr(obj, name)

        def gen(*args: Any, **kwargs: Any) -> Iterator:
            it = f(*args, **kwargs)
            step = self._timed(lambda: next(it, _END), phase)
            while (x := step()) is not _END:
                yield x
        self._replace(obj, name, gen)

    def _replace(self, obj: Any, name: str, new: Callable) -> None:
        own = name in vars(obj)
        old = vars(obj)[name] if own else None
        setattr(obj, name, new)
        self._undo.append(lambda: setattr(obj, name, old) if own else delattr(obj, name))

    def undo(self) -> None:
        for u in reversed(self._undo):
            u()
        self._undo.clear()


_END = object()


def _wrap_sb3(ph: Phases, model) -> None:
    import torch as th
    pol = model.policy
    ph.wrap_generator(model.rollout_buffer, "get", "minibatches (RolloutBuffer.get)")
    ph.wrap(pol, "evaluate_actions", "features, torch.distributions (log-prob, entropy)")
    for mod in (pol.action_net, pol.value_net):
        ph.wrap(mod, "forward", "forward: MLPs and heads")
    for name in ("forward", "forward_actor", "forward_critic"):
        ph.wrap(pol.mlp_extractor, name, "forward: MLPs and heads")
    ph.wrap(th.Tensor, "backward", "backward (autograd)")
    ph.wrap(th.nn.utils, "clip_grad_norm_", "gradient clipping")
    ph.wrap(pol.optimizer, "step", "optimizer (zero_grad, Adam step)")
    ph.wrap(pol.optimizer, "zero_grad", "optimizer (zero_grad, Adam step)")
    ph.wrap(th.Tensor, "item", ".item() / .cpu() reads")
    ph.wrap(th.Tensor, "cpu", ".item() / .cpu() reads")


def _wrap_fast(ph: Phases, model) -> None:
    import torch as th

    from train.learners.sb3 import fast_update as fu
    from train.learners.sb3 import update_kernels as uk
    ph.wrap(th, "index_select", "minibatches (one gather per epoch)")
    ph.wrap(fu._Net, "forward", "forward: matrix products (np.matmul)")  # less the nested passes below
    ph.wrap(uk, "bias_act", "forward: bias and tanh (one compiled pass)")
    ph.wrap(uk, "heads_and_loss", "heads, loss and their gradients (one compiled pass)")
    ph.wrap(fu._Net, "backward", "backward: matrix products (np.matmul)")
    ph.wrap(uk, "act_backward", "backward: bias sums, activation derivatives")
    ph.wrap(fu.MlpUpdate, "_clip_grad_norm", "gradient clipping")
    ph.wrap(model.policy.optimizer, "step", "optimizer (Adam step)")  # its first step
    for name in ("_fused_adam_", "_foreach_add_"):  # then its kernels, called directly
        ph.wrap(th, name, "optimizer (Adam step)")


def _matmul_shapes(dims_pi: list[int], dims_vf: list[int], m: int) -> list[tuple[int, int, int]]:
    """(rows, inner, columns) of every matrix product of one minibatch of ``m`` samples: each
    layer's forward product, weight gradient and (but the first layer's) input gradient."""
    out = []
    for dims in (dims_pi, dims_vf):
        for k, (i, o) in enumerate(zip(dims, dims[1:])):
            out += [(m, i, o), (o, m, i)] + ([(m, o, i)] if k else [])
    return out


def _bare_gemm(shapes: list[tuple[int, int, int]], reps: int, clock: Callable[[], float]) -> dict[str, Any]:
    """The rate of the update's products as bare GEMMs on hot data, with torch's BLAS (``torch.mm``,
    MKL in torch's wheels) and numpy's (``np.matmul``, OpenBLAS in numpy's wheels; on torch's number
    of threads, as the fast path runs it), and of one 1024x128x128 product with each: the least
    time of ``reps`` rounds on ``clock``, the two libraries in turn in each round."""
    import torch as th
    from threadpoolctl import ThreadpoolController
    mats = [(th.randn(a, b), th.randn(b, c), th.empty(a, c)) for a, b, c in shapes]
    mats_np = [tuple(t.numpy() for t in m) for m in mats]
    flop = sum(2 * a * b * c for a, b, c in shapes)
    x, w, o = th.randn(1024, 128), th.randn(128, 128), th.empty(1024, 128)
    runs = {"torch": (lambda: [th.mm(a, b, out=c) for a, b, c in mats], lambda: th.mm(x, w, out=o)),
            "numpy": (lambda: [np.matmul(a, b, out=c) for a, b, c in mats_np],
                      lambda: np.matmul(x.numpy(), w.numpy(), out=o.numpy()))}
    best = {lib: [np.inf, np.inf] for lib in runs}
    with ThreadpoolController().select(user_api="blas").limit(limits=th.get_num_threads()):
        for run, square_run in runs.values():
            for _ in range(5):
                run()
                square_run()
        for _ in range(reps):
            for lib, (run, square_run) in runs.items():
                t0 = clock()
                for _ in range(10):
                    run()
                best[lib][0] = min(best[lib][0], (clock() - t0) / 10)
                t0 = clock()
                for _ in range(100):
                    square_run()
                best[lib][1] = min(best[lib][1], (clock() - t0) / 100)
    out: dict[str, Any] = {lib: {"update_shapes_gflop_per_s": flop / t / 1e9, "update_shapes_ms_per_minibatch": 1e3 * t,
                                 "square_1024x128x128_gflop_per_s": 2 * 1024 * 128 * 128 / sq / 1e9}
                           for lib, (t, sq) in best.items()}
    out["numpy_over_torch"] = out["numpy"]["update_shapes_gflop_per_s"] / out["torch"]["update_shapes_gflop_per_s"]
    return out


def _summary(x: list[float]) -> dict[str, float]:
    return {"median": float(np.median(x)), "min": float(np.min(x)), "max": float(np.max(x))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=12, help="updates timed per path")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--mode", default="centralized", help="training mode (centralized, shared, ctde)")
    a = p.parse_args()
    import torch as th
    from stable_baselines3.common.callbacks import CallbackList

    from coop_env import make_config
    from train.bench.machine import machine_info
    from train.config.settings import TrainConfig
    from train.learners.sb3.lean_ppo import LeanPPO
    from train.learners.sb3.networks import policy_class, policy_kwargs
    from train.learners.sb3.venvs import build_training_venv

    th.set_num_threads(a.threads)
    tc = TrainConfig(mode=a.mode)
    venv0, venv = build_training_venv(make_config(task="circle", preset="pressure"), tc, 0)
    spe = venv0.slots_per_env
    kw = {**policy_kwargs(tc, venv0.layout), "optimizer_kwargs": dict(eps=1e-5, fused=True)}
    model = LeanPPO(policy_class(venv0.layout), venv, n_steps=tc.n_steps, batch_size=tc.batch_size(spe),
                    n_epochs=tc.n_epochs, learning_rate=tc.learning_rate, seed=0, device="cpu", policy_kwargs=kw)
    model._setup_learn(10**9, CallbackList([]))
    cb = CallbackList([])
    cb.init_callback(model)
    cpu_clock = a.threads == 1
    times: dict[str, dict[str, list[float]]] = {k: {"wall": [], "cpu": []} for k in ("sb3", "fast")}
    clock = time.thread_time if cpu_clock else time.perf_counter
    phases = {k: Phases(clock) for k in ("sb3", "fast")}
    phased_s = {k: 0.0 for k in phases}  # the instrumented updates' own time
    for k in range(a.updates + 1):  # the first round warms up (and compiles the fast path's kernels)
        model.collect_rollouts(model.env, cb, model.rollout_buffer, tc.n_steps)
        rb = model.rollout_buffer
        for path in ("sb3", "fast"):
            for timed_phases in (False, True):
                model.rollout_buffer = copy.deepcopy(rb)
                model.fast_update = path == "fast"
                if timed_phases:
                    (_wrap_fast if path == "fast" else _wrap_sb3)(phases[path], model)
                t0, c0, p0 = time.perf_counter(), time.thread_time(), clock()
                try:
                    model.train()
                finally:
                    phases[path].undo()
                if k and not timed_phases:
                    times[path]["wall"].append(time.perf_counter() - t0)
                    times[path]["cpu"].append(time.thread_time() - c0)
                elif timed_phases:
                    phased_s[path] += clock() - p0
                    if not k:
                        phases[path].seconds.clear()
                        phased_s[path] = 0.0
    samples = tc.n_envs * tc.n_steps * spe
    pi_dims = [venv0.layout.actor_obs_dim if a.mode == "ctde" else venv0.observation_space.shape[0],
               *tc.net_arch, venv0.action_space.shape[0]]
    vf_dims = [venv0.observation_space.shape[0], *tc.net_arch, 1]
    fwd_macs = sum(i * o for dims in (pi_dims, vf_dims) for i, o in zip(dims, dims[1:]))
    flop_per_sample = 3 * 2 * fwd_macs * tc.n_epochs  # forward + backward (2x), per sample and epoch
    bare = _bare_gemm(_matmul_shapes(pi_dims, vf_dims, tc.batch_size(spe)), reps=9, clock=clock)
    out: dict[str, Any] = {"machine": machine_info(), "mode": a.mode, "threads": a.threads,
                           "samples_per_update": samples, "env_steps_per_update": samples // spe,
                           "matmul_flop_per_sample": flop_per_sample,
                           "matmul_flop_per_env_step": flop_per_sample * spe, "bare_gemm": bare, "paths": {}}
    for path, t in times.items():
        wall = float(np.median(t["wall"]))
        gflops = flop_per_sample * samples / wall / 1e9
        cpu_gflops = flop_per_sample * samples / float(np.median(t["cpu"])) / 1e9
        total = sum(phases[path].seconds.values())
        timed_total = phased_s[path]
        shares = {name: s / timed_total for name, s in sorted(phases[path].seconds.items(), key=lambda x: -x[1])}
        shares["loss arithmetic, the loop's Python" if path == "sb3" else "the loop's Python"] = max(
            0.0, 1.0 - total / timed_total)
        out["paths"][path] = {
            "ms_per_update": {k: 1e3 * v for k, v in _summary(t["wall"]).items()},
            "cpu_ms_per_update": {k: 1e3 * v for k, v in _summary(t["cpu"]).items()},
            "update_bound_env_steps_per_s": samples // spe / wall, "effective_gflop_per_s": gflops,
            "effective_gflop_per_cpu_s": cpu_gflops,  # what the fraction compares, with one thread
            "fraction_of_bare_gemm": (cpu_gflops if cpu_clock else gflops)
            / bare["torch" if path == "sb3" else "numpy"]["update_shapes_gflop_per_s"],
            "phases": {k: round(v, 4) for k, v in shares.items()}}
    out["fast_vs_sb3"] = {
        "wall_ratio_of_medians": out["paths"]["sb3"]["ms_per_update"]["median"]
        / out["paths"]["fast"]["ms_per_update"]["median"],
        "paired_wall_ratio": _summary([s / f for s, f in zip(times["sb3"]["wall"], times["fast"]["wall"])]),
        "paired_cpu_ratio": _summary([s / f for s, f in zip(times["sb3"]["cpu"], times["fast"]["cpu"])])}
    out["load_average_1min_end"] = machine_info()["load_average_1min"]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
