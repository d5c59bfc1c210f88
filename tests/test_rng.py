"""Per-env Philox streams (coop_env/rng.py) against numpy's Philox, and the core's use of them."""

import numpy as np
import pytest

from coop_env import CoopPushCore
from coop_env import task_kernels as core_mod
from coop_env import trajectories as traj
from coop_env.rng import box_muller, philox_keys, philox_uniforms


@pytest.mark.parametrize("n", [5, 3000])  # serial and threaded draws
def test_philox_uniforms_are_numpy_philox_bit_for_bit(n):
    seqs = np.random.SeedSequence(123).spawn(n)
    keys, ctr = philox_keys(seqs), np.zeros(n, dtype=np.uint64)
    first = philox_uniforms(np.arange(n), keys, ctr, 3)
    ids = np.array([n - 1, 0, n // 2])
    second = philox_uniforms(ids, keys, ctr, 2)
    for row, i in enumerate(ids):
        ref = np.random.Generator(np.random.Philox(seqs[i])).random(20)
        np.testing.assert_array_equal(first[i], ref[:12])
        np.testing.assert_array_equal(second[row], ref[12:20])
    assert ctr[ids].tolist() == [5, 5, 5] and ctr[1] == 3


def test_box_muller_gives_standard_normals():
    u = np.random.default_rng(0).random(200_000)
    z = np.empty(200_000)
    box_muller(u, z)
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    assert abs(np.mean(np.abs(z) < 1.0) - 0.6827) < 0.005


def test_reset_draws_the_documented_stream_of_each_env():
    B, seed = 4, 17
    core = CoopPushCore(B, task="random", preset="hard")
    core.reset(seed=seed)
    core.reset(env_ids=[2])
    n = 4 * core_mod.N_BLOCKS
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(B)):
        u = np.random.Generator(np.random.Philox(ss)).random(2 * n)
        episode = u[n:] if i == 2 else u[:n]
        params, _ = traj.sample_trajectories("random", episode[None, :traj.N_DRAWS])
        np.testing.assert_array_equal(core.params[i], params[0])  # the same compiled sampler
        assert core.mu[i] == 0.3 + 0.4 * episode[traj.N_DRAWS]
    assert core._rng_ctr.tolist() == [core_mod.N_BLOCKS] * 2 + [2 * core_mod.N_BLOCKS, core_mod.N_BLOCKS]


def test_seed_envs_reseeds_only_the_given_envs():
    a, b = CoopPushCore(3), CoopPushCore(1)
    a.reset(seed=0)
    a.seed_envs([41], env_ids=[1])
    a.reset(env_ids=[1])
    b.reset(seed=41)
    np.testing.assert_array_equal(a.params[1], b.params[0])
    np.testing.assert_array_equal(a.cw[1], b.cw[0])
    with pytest.raises(ValueError, match="seed"):
        a.seed_envs([-1], env_ids=[0])
