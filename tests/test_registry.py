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


def test_a_task_carries_its_termination_default(ellipse):
    from coop_env.config import DEFAULT_TERMINATION

    assert TASK_REGISTRY["paper"].termination is None and coop_env.make_config(task="paper").termination is None
    assert coop_env.make_config(task="ellipse").termination == DEFAULT_TERMINATION
    loose = register_task(Task("ellipse-loose", _ellipse, "ellipse, loose bound", termination={"pos": 1.0}))
    try:
        cfg = coop_env.make_config(task="ellipse-loose")
        assert cfg.termination == {"pos": 1.0, "theta": float("inf")}  # a key left out never terminates
        assert coop_env.make_config(task="ellipse-loose", termination=None).termination is None  # given wins
        assert loose.termination == {"pos": 1.0}
    finally:
        del TASK_REGISTRY["ellipse-loose"]
    for bad in ({"pos": -1.0}, {"speed": 1.0}, "never", {}):
        with pytest.raises(ValueError, match="Task termination"):
            Task("bad", _ellipse, "bad", termination=bad)


def test_a_preset_carries_held_out_ranges_outside_its_draws():
    from coop_env.presets import DEFAULT_OOD

    assert PRESET_REGISTRY["pressure"].ood is None and PRESET_REGISTRY["pressure"].held_out() == DEFAULT_OOD
    p = Preset("stiff-fingers", "finger friction x U[0.5, 0.7]", mu_f_scale=(0.5, 0.7),
               ood={"mu_f_scale": [(0.2, 0.4)]})
    assert p.held_out() == {"mu_f_scale": ((0.2, 0.4),)}
    # without ranges of its own a preset whose draws avoid the defaults is held out on them
    assert Preset("plain", "mu_f only", mu_f_scale=(0.5, 0.7)).held_out() == DEFAULT_OOD
    cases = [({"mu": ((0.2, 0.4),)}, "meets the preset's own draws"),  # mu drawn in [0.3, 0.7]
             ({"pressure_centre": ((0.1, 0.3),)}, "meets"),  # centre offset drawn up to 0.2
             ({"pressure_centre": ((0.25, 0.3), (0.3, 0.35))}, "one interval"),
             ({"friction": ((0.1, 0.2),)}, "is not one of"),
             ({"mu": ((0.2, 0.1),)}, "0 < low < high"),
             ({}, "non-empty")]
    for ood, match in cases:
        with pytest.raises(ValueError, match=match):
            Preset("x", "bad", mu=(0.3, 0.7), field=True, centre_offset=0.2, ood=ood)
    with pytest.raises(ValueError, match=r"'low'.*DEFAULT_OOD.*give preset 'low' its own held-out ranges"):
        Preset("low", "mu ~ U[0.1, 0.2]", mu=(0.1, 0.2)).held_out()


def test_registries_are_mappings_that_name_unknown_entries():
    from coop_env.registry import UnknownName

    assert list(TASK_REGISTRY) == list(TASKS) and len(PRESET_REGISTRY) == len(PRESETS)
    with pytest.raises(KeyError, match="task must be one of") as err:
        TASK_REGISTRY["nope"]
    assert isinstance(err.value, UnknownName) and isinstance(err.value, ValueError)
    assert "exists in that process only" in str(err.value) and "coop_push.plugins" in str(err.value)
    with pytest.raises(ValueError, match="is not the entry's name"):
        TASK_REGISTRY["other"] = TASK_REGISTRY["circle"]
    with pytest.raises(TypeError, match="register_task takes a Task"):
        register_task(PRESET_REGISTRY["none"])
