"""Compiled-kernel plumbing: phase counters, borrowed bundles, compiled task draws, threading layer."""

import importlib.metadata
import os
import sys
from collections import namedtuple

import numba
import numpy as np
import pytest
from numba import njit

from coop_env import CoopPushCore, phase_timers
from coop_env import trajectories as traj
from coop_env.jit import borrow


def _rollout(core: CoopPushCore, steps: int = 30) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    out = [core.reset(seed=11)]
    for _ in range(steps):
        obs, rew, term, trunc, _ = core.step(rng.uniform(-1, 1, (core.num_envs, 3, 2)))
        out += [obs, rew, core.q.copy(), core.v.copy()]
        if core.done.any():
            out.append(core.reset(env_ids=core.done))
    return out


@pytest.mark.parametrize("B", [3, 70])  # serial and threaded kernels
def test_phase_timers_count_every_phase_and_change_no_number(B):
    plain, timed = CoopPushCore(B, max_cycles=8), CoopPushCore(B, max_cycles=8)
    counters = phase_timers.attach(timed)
    for a, b in zip(_rollout(plain), _rollout(timed)):
        np.testing.assert_array_equal(a, b)
    totals = dict(zip(phase_timers.PHASES, counters.sum(axis=0)))
    assert all(v > 0 for v in totals.values()), totals  # 30 steps of 8-step episodes: resets counted too
    assert totals["cells"] < totals["physics"]  # the cell passes are part of the physics
    assert phase_timers.ticks_per_second() > 1e6
    phase_timers.detach(timed)
    assert timed._solver.timers is None
    before = counters.copy()
    timed.step(np.zeros((B, 3, 2)))
    np.testing.assert_array_equal(counters, before)  # detached: nothing counted


def test_borrowed_bundle_reads_and_writes_the_callers_arrays():
    Pair = namedtuple("Pair", ["a", "b", "scale"])

    @njit
    def scaled_sum(p):
        p = borrow(p)
        s = 0.0
        for k in range(p.a.shape[0]):
            p.b[k] = p.a[k] * p.scale
            s += p.b[k]
        return s

    p = Pair(np.arange(5.0), np.zeros(5), 2.0)
    assert scaled_sum(p) == 20.0
    np.testing.assert_array_equal(p.b, 2.0 * np.arange(5.0))


@pytest.mark.parametrize("task", sorted(traj.TASK_REGISTRY))
def test_compiled_task_draw_equals_one_call_per_row(task):
    t = traj.TASK_REGISTRY[task]
    u = np.random.default_rng(5).uniform(size=(7, traj.N_DRAWS))
    ids = np.array([6, 0, 3, 1, 5, 2, 4], dtype=np.int64)
    params, q0 = np.full((7, 3, traj.N_PARAMS), np.nan), np.zeros((7, 3))
    traj.sample_batch(t, ids, u, params, q0)
    ref = np.zeros((7, 3, traj.N_PARAMS))
    for j, i in enumerate(ids):
        if t.random_pose:
            ref[i, 0, traj.C0], ref[i, 1, traj.C0] = -0.2 + 0.4 * u[j, 0], -0.2 + 0.4 * u[j, 1]
            ref[i, 2, traj.C0] = -np.pi + 2 * np.pi * u[j, 2]
        t.sample(np.ascontiguousarray(u[j]), ref[i])  # the compiled draw, one call per row
    np.testing.assert_array_equal(params, ref)


@pytest.mark.skipif(not sys.platform.startswith("linux") or "NUMBA_THREADING_LAYER" in os.environ
                    or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ, reason="linux, default layer priority")
def test_threaded_kernels_run_on_tbb_where_the_wheel_is_installed():
    try:
        importlib.metadata.distribution("tbb")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("tbb is not installed")
    core = CoopPushCore(70)
    core.reset(seed=0)
    core.step(np.zeros((70, 3, 2)))
    assert numba.threading_layer() == "tbb"
