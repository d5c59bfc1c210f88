"""Learned wrench + minimax LP (train/learners/sb3/wrench.py): the split, the residual base, bad input, a run."""

import numpy as np
import pytest

from baselines.coordination import minimax_distribution
from baselines.policy import make_policy
from coop_env import make_config
from train.cli import main
from train.config.methods import method_of
from train.learners.frameworks import load_policy
from train.learners.sb3.trained import WrenchTrainedPolicy
from train.learners.sb3.wrench import WrenchMap, WrenchVecEnv, wrench_scale

CFG = make_config(max_cycles=40)


def test_wrench_actions_reach_the_core_as_the_minimax_split():
    env = WrenchVecEnv(4, config=CFG, seed=3)
    env.reset()
    a = np.random.default_rng(0).uniform(-0.4, 0.4, (4, 3)).astype(np.float32)
    env.step_async(a)
    env.step_wait()
    res = env.wrench_map.last_result
    u = a * wrench_scale(CFG)
    assert np.allclose(env.wrench_map.last_wrench, u)
    assert res.reachable.all()
    # the core applied the LP's forces, and they produce the asked object-frame wrench
    assert np.allclose(env.core.forces, res.forces, atol=1e-9)
    assert np.allclose(np.einsum("ij,bj->bi", CFG.grasp.W, res.forces.reshape(4, -1)), u, atol=1e-9)
    ref = minimax_distribution(CFG.grasp.W, u, CFG.mu_f, CFG.f_max)
    assert np.allclose(res.max_normal, ref.max_normal)


def test_residual_with_zero_correction_is_the_planner():
    B = 3
    env = WrenchVecEnv(B, config=CFG, residual=True, seed=5)
    env.reset()
    planner = make_policy("baseline", CFG, B)
    planner.reset(None)
    for _ in range(5):
        s = env.core.state()
        ref = planner.act_batch(None, s)
        got = env.applied_actions(np.zeros((B, 3)))
        assert np.allclose(got, ref, atol=1e-7)
        env.core.step(got)


def test_bad_input_names_the_option():
    with pytest.raises(ValueError, match="action_mode"):
        WrenchMap(make_config(action_mode="force"), 2)
    with pytest.raises(ValueError, match="mode='centralized'"):
        WrenchVecEnv(2, config=CFG, mode="shared")
    with pytest.raises(ValueError, match="action must be one of"):
        method_of({"mode": "centralized", "action": "torque"})
    assert method_of({"mode": "shared"}).action == "finger"  # runs written before the option


def test_train_load_and_evaluate_a_wrench_run(tmp_path):
    out = tmp_path / "wrench"
    rc = main(["train", "--mode", "centralized", "--action", "wrench", "--residual",
               "--timesteps", "256", "--n-envs", "2", "--n-steps", "64", "--n-minibatches", "2",
               "--n-epochs", "1", "--max-cycles", "40", "--net-arch", "8", "--eval-freq", "0",
               "--out", str(out), "--no-progress", "--quiet"])
    assert rc == 0
    pol = load_policy(out, CFG, num_envs=2)
    assert isinstance(pol, WrenchTrainedPolicy) and pol.residual
    assert main(["train", "--mode", "shared", "--action", "wrench", "--timesteps", "64",
                 "--out", str(tmp_path / "bad")]) == 2
    assert main(["evaluate", "--policy", str(out), "--episodes", "2"]) == 0
