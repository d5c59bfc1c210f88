"""The layout module: named slices match what the core writes, the action mapping and its inverse,
the cone edges, agent names, and the README's observation table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import coop_env
from coop_env import CoopPushCore, make_config
from coop_env import layout as L

FOUR = [{"edge": 0, "s": 0.3}, {"edge": 0, "s": 0.7}, {"edge": 1, "s": 0.5}, {"edge": 2, "s": 0.5}]


@pytest.mark.parametrize("contacts", [None, FOUR])
def test_named_slices_match_the_core(contacts) -> None:
    core = CoopPushCore(num_envs=3, preset="hard", task="figure8", contacts=contacts)
    N = core.n_fingers
    O, S = L.obs_layout(N), L.state_layout(N)
    assert (O.dim, S.dim) == (18 + N, 16 + 2 * N) == (core.obs_dim, core.state_dim)
    core.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, *_ = core.step(rng.uniform(-1, 1, (3, N, 2)))
    state = core.state()
    qd, dqd, _ = core.reference()
    ep, eth = core.errors()
    np.testing.assert_allclose(np.hypot(*obs[:, 0, O.pos_err].T) * L.POS_SCALE, ep, rtol=1e-5)
    np.testing.assert_allclose(obs[:, 0, O.theta_err][:, 0] * L.THETA_SCALE, eth, rtol=1e-5)
    np.testing.assert_allclose(obs[:, 0, O.ref_omega][:, 0] * L.OMEGA_SCALE, dqd[:, 2], rtol=1e-5)
    np.testing.assert_allclose(obs[:, 1, O.heading], np.stack([np.cos(core.q[:, 2]), np.sin(core.q[:, 2])], 1),
                               rtol=1e-6)
    np.testing.assert_allclose(obs[0, :, O.contact] * L.POS_SCALE, core.grasp.points, rtol=1e-6)
    np.testing.assert_allclose(obs[0, :, O.normal], core.grasp.normals, rtol=1e-6)
    np.testing.assert_array_equal(obs[1, :, O.agent_id], np.eye(N))
    np.testing.assert_array_equal(obs[:, :, : L.OBS_SHARED], np.repeat(obs[:, :1, : L.OBS_SHARED], N, axis=1))
    np.testing.assert_allclose(state[:, S.pose], core.q, rtol=1e-6)
    np.testing.assert_allclose(state[:, S.vel], core.v, rtol=1e-6)
    np.testing.assert_allclose(state[:, S.ref_pose], qd, rtol=1e-6)
    np.testing.assert_allclose(state[:, S.time][:, 0], core.t, rtol=1e-6)
    np.testing.assert_allclose(state[:, S.finger_forces], core.forces.reshape(3, -1), rtol=1e-6)
    assert O.span("pos_err", "ref_alpha") == slice(0, 12) and O["agent_id"] == O.agent_id
    with pytest.raises(AttributeError, match="entries are"):
        _ = O.velocity
    with pytest.raises(ValueError, match="n_fingers"):
        L.obs_layout(0)


@pytest.mark.parametrize("mode", ["normalized", "force"])
def test_action_mapping_is_the_simulators_and_inverts(mode: str) -> None:
    cfg = make_config(preset="hard", action_mode=mode, f_max=40.0)
    core = CoopPushCore(num_envs=4, config=cfg)
    core.reset(seed=5)
    rng = np.random.default_rng(1)
    a = rng.uniform(-1.3, 1.3, (4, 3, 2)) * (1.0 if mode == "normalized" else 30.0)
    core.step(a)
    # bit for bit the forces the kernel applied (with the true cone of each env)
    f = L.actions_to_forces(a, cfg, mu_true=core.mu_f_true[:, None])
    np.testing.assert_array_equal(f, core.forces)
    nominal = L.actions_to_forces(a, cfg)
    if mode == "normalized":
        np.testing.assert_array_equal(nominal[..., 0], 40.0 * 0.5 * (np.clip(a[..., 0], -1, 1) + 1.0))
        np.testing.assert_allclose(np.abs(nominal[..., 1]), 0.8 * nominal[..., 0] * np.minimum(np.abs(a[..., 1]), 1))
        back = L.forces_to_actions(nominal, cfg)
        np.testing.assert_allclose(back, np.clip(a, -1, 1), atol=1e-12)
        np.testing.assert_array_equal(L.forces_to_actions(np.zeros((2, 2)), cfg), [[-1.0, 0.0]] * 2)
    else:
        np.testing.assert_array_equal(nominal[..., 0], np.clip(a[..., 0], 0, 40.0))
        np.testing.assert_array_equal(L.forces_to_actions(nominal, cfg), nominal)
    with pytest.raises(ValueError, match="shape"):
        L.actions_to_forces(np.zeros((3, 3)), cfg)


def test_warm_start_slots_and_reward_scales_are_the_kernels() -> None:
    core = CoopPushCore(num_envs=4, task="line", preset="pressure")
    assert core._newton_cache.shape == (4, L.WARM_START_DIM) == (4, 14)
    assert [L.WARM_START[n] for n in L.WARM_START.names] == [slice(0, 1), slice(1, 4), slice(4, 14)]
    core.reset(seed=0)
    for _ in range(20):  # pushed hard enough to slide: Newton runs and keeps its start
        core.step(np.tile([[1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]], (4, 1, 1)))
    ws = core._newton_cache
    np.testing.assert_array_equal(ws[:, L.WARM_START.valid], 1.0)
    assert (np.abs(ws[:, L.WARM_START.twist]).sum(1) > 0).all()
    core.reset(env_ids=[2])
    np.testing.assert_array_equal(ws[2], 0.0)
    # the reward's tracking terms use the named scales (zero force weight, no termination)
    core = CoopPushCore(num_envs=3, reward_weights={"force": 0.0}, termination=None)
    core.reset(seed=1)
    _, reward, *_ = core.step(np.zeros((3, 3, 2)))
    ep, eth = core.errors()
    tracking = np.exp(-ep / L.REWARD_POS_SCALE) + 0.5 * np.exp(-np.abs(eth) / L.REWARD_THETA_SCALE)
    np.testing.assert_allclose(reward, tracking, rtol=1e-12)
    assert make_config(f_max=None, action_mode="force").force_scale == L.UNBOUNDED_FORCE_SCALE


def test_cone_edges() -> None:
    g = coop_env.make_grasp(coop_env.paper_triangle(), None)
    E = L.cone_edges(g.W, 0.8)
    for i in range(3):
        np.testing.assert_allclose(E[:, 2 * i], g.W[:, 2 * i: 2 * i + 2] @ [1.0, 0.8])
        np.testing.assert_allclose(E[:, 2 * i + 1], g.W[:, 2 * i: 2 * i + 2] @ [1.0, -0.8])
    Eb = L.cone_edges(np.stack([g.W, g.W]), np.array([0.8, 0.0]))  # one mu per batch row
    np.testing.assert_array_equal(Eb[0], E)
    np.testing.assert_array_equal(Eb[1, :, 0::2], g.W[:, 0::2])
    # the edge weights give back the force: lam+ (1, mu) + lam- (1, -mu)
    fn, ft = L.edge_weights_to_force(2.0, 0.5, 0.8)
    assert (fn, ft) == (2.5, 0.8 * 1.5)
    assert L.cone_edge_pair(1.0, 0.5, 0.8) == (1.0 + 0.8 * 0.5, 1.0 - 0.8 * 0.5)


def test_agent_names_and_env_spaces_follow_the_layout() -> None:
    assert L.agent_names(3) == ["finger_0", "finger_1", "finger_2"]
    assert L.agent_index("finger_2", 3) == 2
    with pytest.raises(ValueError, match="finger_3"):
        L.agent_index("finger_3", 3)
    par = coop_env.parallel_env(contacts=FOUR)
    assert par.possible_agents == L.agent_names(4)
    assert par.observation_space("finger_0").shape == (L.obs_dim(4),)
    assert par.state_space.shape == (L.state_dim(4),)


def test_readme_tables_are_the_layout() -> None:
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert L.observation_table() in readme
    assert L.state_table() in readme
