"""Task and preset registries: adding a task is one function and one entry."""

import numpy as np
import pytest
from numba import njit

import coop_env
from coop_env import CoopPushCore
from coop_env.presets import PRESET_REGISTRY, PRESETS, Preset, register_preset
from coop_env.trajectories import AMP, FREQ, PHASE, TASK_REGISTRY, TASKS, Task, evaluate, register_task


@njit(cache=True)
def _ellipse(u, p):
    """X = a cos wt, Y = b sin wt about the random centre; theta held."""
    a, b = 0.1 + 0.1 * u[6], 0.05 + 0.05 * u[7]
    w = 2 * np.pi / (6.0 + 6.0 * u[8])
    p[0, AMP], p[0, FREQ], p[0, PHASE] = a, w, np.pi / 2
    p[1, AMP], p[1, FREQ] = b, w


@pytest.fixture
def ellipse():
    task = register_task(Task("ellipse", _ellipse, "ellipse of semi-axes 0.1-0.2 m and 0.05-0.1 m"))
    yield task
    del TASK_REGISTRY["ellipse"]


def test_a_registered_task_runs_in_the_core_and_the_envs(ellipse):
    assert "ellipse" in TASKS and TASKS[-1] == "ellipse"
    core = CoopPushCore(8, task="ellipse", preset="pressure")
    core.reset(seed=3)
    amp = core.params[:, 0, AMP]
    assert ((amp >= 0.1) & (amp < 0.2)).all() and (core.params[:, 2, AMP] == 0).all()
    qd, _, _ = evaluate(core.params, core.t)
    assert np.abs(core.q - qd).max() <= 0.05 + 1e-12  # start = reference at t = 0 + small offset
    for _ in range(5):
        obs, rew, term, trunc, info = core.step(np.zeros((8, 3, 2)))
    assert np.isfinite(obs).all() and np.isfinite(rew).all()
    # the reference the core tracks is the family evaluated at the env's parameters
    np.testing.assert_allclose(core.reference()[0], evaluate(core.params, core.t)[0])
    env = coop_env.parallel_env(task="ellipse")
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    assert len(obs) == 3


def test_registering_twice_or_a_bad_entry_is_an_error(ellipse):
    with pytest.raises(ValueError, match="already registered"):
        register_task(Task("ellipse", _ellipse, "again"))
    with pytest.raises(TypeError, match="callable"):
        Task("bad", None, "no sampler")
    with pytest.raises(ValueError, match="task must be one of"):
        coop_env.make_config(task="nope")


def test_a_registered_preset_draws_its_ranges():
    register_preset(Preset("slippery", "low table friction", mu=(0.1, 0.2)))
    try:
        core = CoopPushCore(500, preset="slippery")
        core.reset(seed=0)
        assert core.mu.min() >= 0.1 and core.mu.max() < 0.2 and core.mu.max() > 0.19
        np.testing.assert_array_equal(core.sF, 1.0)
        assert "slippery" in PRESETS
    finally:
        del PRESET_REGISTRY["slippery"]
    with pytest.raises(ValueError, match="share"):
        Preset("both", "bad", field=True, centre_offset=0.1, force_scale=(0.5, 1.5))
    with pytest.raises(ValueError, match="mu"):
        Preset("neg", "bad", mu=(-0.1, 0.5))
