"""Exact friction parameters through ``CoopPushCore.reset(options=...)`` and their read-back."""

import numpy as np
import pytest

from coop_env import CoopPushCore
from coop_env.core import FRICTION_OPTIONS
from coop_env.friction import GRAVITY


def _cop(core):
    return (core.cw @ core.quad.points) / core.cw.sum(1, keepdims=True)


@pytest.mark.parametrize("preset", ["none", "paper", "pressure", "hard"])
def test_read_back_options_reproduce_the_friction_and_the_rollout(preset):
    a, b = CoopPushCore(3, preset=preset), CoopPushCore(3, preset=preset)
    a.reset(seed=5)
    b.reset(seed=6, options=a.friction_params())
    for k in ("cw", "mass", "inertia", "mu", "sF", "sT", "mu_f_true", "_stick"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert set(a.friction_params()) == set(FRICTION_OPTIONS)
    b.reset(seed=5, options=a.friction_params())  # same trajectories too: same rollout
    act = np.random.default_rng(0).uniform(-1, 1, (3, 3, 2))
    for _ in range(20):
        ra, rb = a.step(act), b.step(act)
    np.testing.assert_array_equal(ra[0], rb[0])


def test_overriding_mu_keeps_the_rest_of_the_draw():
    ref, core = CoopPushCore(4, preset="hard"), CoopPushCore(4, preset="hard")
    ref.reset(seed=2)
    core.reset(seed=2, options={"mu": [0.2, 0.25, 0.8, 0.9]})
    np.testing.assert_array_equal(core.mu, [0.2, 0.25, 0.8, 0.9])
    np.testing.assert_array_equal(core.params, ref.params)
    np.testing.assert_array_equal(core.q, ref.q)
    np.testing.assert_array_equal(core._rng_ctr, ref._rng_ctr)
    for k in ("pressure_coef", "pressure_centre", "mu_f_scale", "mass_scale"):
        np.testing.assert_array_equal(core.friction_params()[k], ref.friction_params()[k], err_msg=k)
    np.testing.assert_allclose(core.cw.sum(1), core.mu * core.mass * GRAVITY, rtol=1e-12)
    np.testing.assert_allclose(_cop(core), _cop(ref), atol=1e-12)


def test_partial_reset_options_apply_to_those_envs_only():
    core = CoopPushCore(5, preset="paper")
    core.reset(seed=0)
    before = core.friction_params()
    core.reset(env_ids=[1, 3], options={"force_scale": 2.0, "torque_scale": [0.3, 0.4], "mass_scale": 1.5,
                                        "mu_f_scale": 0.5})
    got = core.friction_params([1, 3])
    np.testing.assert_array_equal(got["force_scale"], [2.0, 2.0])
    np.testing.assert_array_equal(got["torque_scale"], [0.3, 0.4])
    np.testing.assert_allclose(core.mass[[1, 3]], 1.5 * core.body.mass)
    np.testing.assert_allclose(core.mu_f_true[[1, 3]], 0.5 * core.cfg.mu_f)
    for k, v in before.items():
        np.testing.assert_array_equal(core.friction_params([0, 2, 4])[k], v[[0, 2, 4]], err_msg=k)


@pytest.mark.parametrize("preset", ["pressure", "none"])
def test_centre_of_pressure_is_placed_exactly_where_asked(preset):
    core = CoopPushCore(3, preset=preset)
    centres = 0.2 * core.body.vertices  # towards each vertex (a tilted field reaches ~0.22 of the way)
    core.reset(seed=1, options={"pressure_centre": centres})
    np.testing.assert_allclose(_cop(core), centres, atol=1e-12)
    np.testing.assert_array_equal(core.friction_params()["pressure_centre"], centres)
    assert (core.cw > 0).all()
    # beyond the hard preset's 20 % of the radius: a field leaning the same way carries it
    R, d = core.body.radius, core.body.vertices[0] / np.linalg.norm(core.body.vertices[0])
    coef = np.array([2 * d[0], 2 * d[1], 0.0, 0.0, 0.0])
    core.reset(options={"pressure_coef": coef, "pressure_centre": 0.35 * R * d})
    np.testing.assert_array_equal(core._coef, np.broadcast_to(coef, (3, 5)))
    np.testing.assert_allclose(_cop(core), [0.35 * R * d] * 3, atol=1e-12)
    with pytest.raises(ValueError, match="no positive pressure field"):
        core.reset(options={"pressure_centre": 0.35 * R * d})  # a tilt alone cannot


@pytest.mark.parametrize("options, match", [
    ({"friction": 0.5}, "unknown keys.*allowed keys"),
    ({"mu": 0.0}, "mu.*> 0"),
    ({"mu": -0.1}, "mu.*> 0"),
    ({"mu": np.nan}, "mu.*finite"),
    ({"mass_scale": [1.0, 2.0]}, "mass_scale.*shape"),
    ({"force_scale": "big"}, "force_scale.*numbers"),
    ({"pressure_coef": [1.0, 2.0]}, "pressure_coef.*shape"),
    ({"pressure_centre": [1.0, 0.0]}, "pressure_centre.*inside the body"),
    ({"pressure_centre": [0.0, 0.0], "pressure_coef": [40.0, 0, 0, 0, 0]}, "no positive pressure field"),
    ([("mu", 0.5)], "options must be a dict"),
])
def test_bad_options_raise_and_change_nothing(options, match):
    core = CoopPushCore(3, preset="pressure")
    core.reset(seed=0)
    snap, ctr = core.get_snapshot(), core._rng_ctr.copy()
    with pytest.raises(ValueError, match=match):
        core.reset(seed=9, options=options)
    np.testing.assert_array_equal(core._rng_ctr, ctr)
    for k, v in snap.items():
        np.testing.assert_array_equal(getattr(core, k), v, err_msg=k)

