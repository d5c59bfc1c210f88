"""Batched core: compiled task kernels against their numpy reference, batch/single equivalence,
pressure draws."""

import numpy as np
import pytest
from numpy_reference import post_step

from coop_env import CoopPushCore

TASKS = ["paper", "circle", "figure8", "line", "random", "hold"]


@pytest.mark.parametrize("B", [1, 70])  # serial and parallel kernels
@pytest.mark.parametrize("task", TASKS)
def test_compiled_post_step_matches_numpy_reference(B, task):
    core = CoopPushCore(B, task=task, preset="hard")
    core.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs, rew, term, trunc, info = core.step(rng.uniform(-1, 1, (B, 3, 2)))
        obs2, rew2, term2, trunc2, info2 = post_step(core)
        np.testing.assert_allclose(obs, obs2, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(rew, rew2, rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(term, term2)
        np.testing.assert_array_equal(trunc, trunc2)
        for k in ("pos_err", "theta_err", "max_normal"):
            np.testing.assert_allclose(info[k], info2[k], rtol=1e-10, atol=1e-12)


def test_env_zero_of_a_batch_equals_single_env_with_same_seed():
    single, batch = CoopPushCore(1, task="random"), CoopPushCore(5, task="random")
    o1, o5 = single.reset(seed=9), batch.reset(seed=9)
    np.testing.assert_array_equal(o1[0], o5[0])
    rng = np.random.default_rng(1)
    for _ in range(50):
        a = rng.uniform(-1, 1, (5, 3, 2))
        r1 = single.step(a[:1])
        r5 = batch.step(a)
        np.testing.assert_array_equal(r1[0][0], r5[0][0])
        assert r1[1][0] == r5[1][0]
    np.testing.assert_array_equal(single.state()[0], batch.state()[0])


@pytest.mark.parametrize("preset", ["pressure", "hard"])
def test_pressure_draws_are_nonnegative_with_centre_where_asked(preset):
    core = CoopPushCore(2000, preset=preset, task="line")
    core.reset(seed=0)
    assert (core.cw >= 0).all()
    cop = (core.cw @ core.quad.points) / core.cw.sum(1, keepdims=True)
    if preset == "pressure":
        np.testing.assert_allclose(cop, 0.0, atol=1e-10)
    else:
        assert np.linalg.norm(cop, axis=1).max() <= 0.2 * core.body.radius + 1e-9
        assert np.linalg.norm(cop, axis=1).max() > 0.05 * core.body.radius
    assert core.mu.min() >= 0.3 and core.mu.max() <= 0.7


def test_step_single_is_step_of_a_single_env_with_scalars():
    a, b = CoopPushCore(1, task="hold", preset="hard", max_cycles=9), CoopPushCore(1, task="hold", preset="hard",
                                                                                  max_cycles=9)
    with pytest.raises(ValueError, match="reset"):
        a.step_single(np.zeros((1, 3, 2)))
    a.reset(seed=3)
    b.reset(seed=3)
    rng = np.random.default_rng(0)
    for k in range(12):
        act = rng.uniform(-1.2, 1.2, (1, 3, 2))
        o1, r1, te1, tr1, i1 = a.step_single(act, checked=k % 2 == 1)
        o2, r2, te2, tr2, i2 = b.step(act)
        np.testing.assert_array_equal(o1, o2)
        assert (type(r1), type(te1), type(tr1)) == (float, bool, bool)
        assert (r1, te1, tr1) == (r2[0], te2[0], tr2[0]) and a.done[0] == b.done[0]
        assert i1.keys() == i2.keys()
        for key, val in i1.items():
            np.testing.assert_array_equal(val, i2[key][0])
        assert not np.shares_memory(o1, a.step_single(act)[0])  # a fresh array each call
        b.step(act)
        if a.done[0]:
            a.reset()
            b.reset()
    with pytest.raises(ValueError, match="finite"):
        a.step_single(np.full((1, 3, 2), np.nan))
    with pytest.raises(ValueError, match="shape"):
        a.step_single(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="num_envs=1"):
        CoopPushCore(2).step_single(np.zeros((2, 3, 2)))


def test_force_mode_clips_to_cone_and_limits():
    core = CoopPushCore(1, action_mode="force", f_max=30.0)
    core.reset(seed=0)
    core.step_forces(np.array([[[50.0, 100.0], [-3.0, 1.0], [10.0, -20.0]]]))
    np.testing.assert_allclose(core.forces[0], [[30.0, 24.0], [0.0, 0.0], [10.0, -8.0]])


def test_partial_reset_returns_the_same_observations_as_a_full_recompute():
    core = CoopPushCore(300, task="figure8", preset="hard")
    core.reset(seed=1)
    core.step(np.random.default_rng(0).uniform(-1, 1, (300, 3, 2)))
    ids = np.array([3, 77, 150, 299])
    obs = core.reset(env_ids=ids)
    np.testing.assert_array_equal(obs, core.observations())
    assert (core.steps[ids] == 0).all() and (np.delete(core.steps, ids) == 1).all()
    mask = np.zeros(300, dtype=bool)
    mask[[5, 6]] = True
    core.reset(env_ids=mask)
    assert core.steps[5] == 0 and core.steps[7] == 1
    with pytest.raises(ValueError, match="env_ids"):
        core.reset(env_ids=[300])


def test_same_step_autoreset_matches_a_manual_reset():
    kw = dict(task="hold", preset="hard", max_cycles=7)
    a, b = CoopPushCore(6, **kw), CoopPushCore(6, **kw)
    a.reset(seed=4)
    b.reset(seed=4)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(16):
        act = rng.uniform(-1, 1, (6, 3, 2))
        oa, ra, ta, tra, ia = a.step(act, autoreset=True)
        ob, rb, tb, trb, ib = b.step(act)
        np.testing.assert_array_equal(tra, (b.steps >= 7) & ~tb)  # truncation comes from the kernel
        done = tb | trb
        np.testing.assert_array_equal(ia["reset_ids"], np.flatnonzero(done))
        np.testing.assert_array_equal(ia["final_obs"], ob[done])
        np.testing.assert_array_equal(ia["final_state"], b.state()[done])
        if done.any():
            ob = b.reset(env_ids=done)
            ended += int(done.sum())
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
    assert ended >= 6
    with pytest.raises(ValueError, match="autoreset"):
        a.step(act, autoreset="yes")


def test_compiled_kernels_are_loaded_from_the_cache_in_a_new_process():
    # the bundled kernels keep numba's on-disk cache (cache=True) for the serial and threaded twins
    import subprocess
    import sys

    CoopPushCore(70).reset(seed=0)  # compiled (or loaded) here, so the cache exists
    code = ("import numpy as np; from coop_env import CoopPushCore; from coop_env import task_kernels as tk\n"
            "for B in (1, 70):\n"
            "    c = CoopPushCore(B); c.reset(seed=0); c.step(np.zeros((B, 3, 2)))\n"
            "print(all(len(getattr(tk, k).stats.cache_hits) > 0 and not getattr(tk, k).stats.cache_misses\n"
            "          for k in ('step_serial', 'step_parallel', 'reset_serial', 'post_serial')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.stdout.strip().splitlines()[-1] == "True", out.stdout + out.stderr


def test_truncate_marks_envs_for_reset_done():
    """A truncation decided outside the core (``truncate``) is reset by ``reset_done`` with the
    core's own dones; bad indices are refused."""
    core = CoopPushCore(num_envs=4, task="circle", preset="pressure")
    obs0 = core.reset(seed=1)
    obs, *_ = core.step(np.zeros((4, core.n_fingers, 2)))
    core.truncate([2])
    out, final = core.reset_done(obs)
    assert final["reset_ids"].tolist() == [2]
    np.testing.assert_array_equal(final["final_obs"][0], obs[2])
    assert not np.array_equal(out[2], obs[2]) and np.array_equal(out[0], obs[0])
    assert not core.done.any() and obs0.shape == out.shape
    with pytest.raises(ValueError, match="env_ids"):
        core.truncate([4])
