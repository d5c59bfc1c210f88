"""The planner as a policy: tracking, ablations, sampling refusal, no wind-up, batched and single
env interfaces (baselines.policy; paper Section III-IV, docs/design.md, errata 4 and 8)."""

import numpy as np
import pytest

from baselines.hinf import DEFAULT_GAIN_MARGIN, hinf_design
from baselines.policy import (
    POLICY_NAMES,
    default_rho,
    make_policy,
    policy_requirements,
)
from baselines.sampled import is_sampled_stable
from coop_env import CoopPushCore, grasp_matrix, make_config

#: After 6 s on the paper task at 10 ms with the default rho, every env of every preset must
#: stay within these (measured maxima over seeds 0-7: 5.5 mm and 0.038 rad, under 'hard').
POS_THRESHOLD = 0.01  # m
THETA_THRESHOLD = 0.06  # rad


def _paper_cfg(preset="paper", **kw):
    base = dict(task="paper", preset=preset, f_max=None, action_mode="force", termination=None,
                max_cycles=10**6)
    base.update(kw)
    return base


def _run(name, B, seconds, seed=0, preset="paper", policy_kw=None, **cfg_kw):
    core = CoopPushCore(B, **_paper_cfg(preset, **cfg_kw))
    obs = core.reset(seed=seed)
    pol = make_policy(name, core.cfg, B, core=core, **(policy_kw or {}))
    pol.reset()
    n = int(round(seconds / core.cfg.control_dt))
    ep, eth, th = np.zeros((n, B)), np.zeros((n, B)), np.zeros((n, B))
    for k in range(n):
        obs, _, _, _, info = core.step(pol.act_batch(obs, core.state()))
        qd = core.reference()[0]
        ep[k] = info["pos_err"]
        eth[k] = core.q[:, 2] - qd[:, 2]  # unwrapped: a spinning object shows
        th[k] = np.linalg.norm(pol.controller.theta, axis=(1, 2))
    return {"ep": ep, "eth": eth, "theta": th, "policy": pol, "core": core}


@pytest.mark.parametrize("preset", ["none", "paper", "pressure", "hard"])
def test_tracking_after_6s_under_every_preset(preset):
    r = _run("baseline", 4, 7.0, seed=0, preset=preset)
    k = 600  # t >= 6 s at 10 ms
    assert r["policy"].rho == default_rho(0.01)
    assert r["ep"][k:].max() < POS_THRESHOLD, r["ep"][k:].max(axis=0)
    assert np.abs(r["eth"][k:]).max() < THETA_THRESHOLD, np.abs(r["eth"][k:]).max(axis=0)


def test_nn_reduces_tracking_error_against_pd_lp():
    k = 600
    base = _run("baseline", 4, 8.0, seed=3)
    pd = _run("pd-lp", 4, 8.0, seed=3)
    rms_b = np.sqrt((base["ep"][k:] ** 2).mean(axis=0))
    rms_p = np.sqrt((pd["ep"][k:] ** 2).mean(axis=0))
    assert np.all(rms_b < 0.3 * rms_p), (rms_b, rms_p)  # measured: ~10x smaller
    assert np.all(pd["theta"] == 0)


def test_wrong_adaptation_sign_diverges():
    """Erratum 4: Theta' = -eta Xi^T B^T P e drives the estimate away; the right sign converges."""
    good = _run("baseline", 1, 6.0, seed=0)
    bad = _run("baseline", 1, 6.0, seed=0, policy_kw={"adaptation_sign": -1})
    k = 500
    err_good = good["ep"][k:].max()
    err_bad = bad["ep"][k:]
    assert err_good < POS_THRESHOLD
    assert not np.all(np.isfinite(err_bad)) or np.nanmax(err_bad) > 10 * err_good
    assert np.nanmax(bad["theta"]) > 10 * good["theta"].max() or not np.isfinite(bad["theta"]).all()


def test_refuses_rho_the_period_cannot_hold():
    cfg = make_config(**_paper_cfg())  # control_dt = 10 ms
    with pytest.raises(ValueError, match=r"rho=0.1 .*10 ms"):
        make_policy("baseline", cfg, rho=0.1)
    with pytest.raises(ValueError, match=r"rho=0.05"):
        make_policy("pd-lp", cfg, rho=0.05)
    make_policy("baseline", cfg, rho=0.3)  # stable at 10 ms (gain margin ~1.5)
    fast = make_config(**_paper_cfg(control_dt=0.001, physics_dt=0.001))
    assert make_policy("baseline", fast, rho=0.1).rho == 0.1
    # default rho: the smallest the period holds with the 6 dB margin
    p = make_policy("baseline", cfg)
    assert is_sampled_stable(hinf_design(p.rho), 0.01, DEFAULT_GAIN_MARGIN, p.eta)
    assert not is_sampled_stable(hinf_design(0.97 * p.rho), 0.01, DEFAULT_GAIN_MARGIN, p.eta)
    assert make_policy("baseline", fast).rho < 0.12 < p.rho


def test_no_windup_under_force_limit():
    """f_max = 30 N, paper task, 15 s: frozen adaptation keeps Theta and the orientation error
    bounded; the unprotected law winds up and the object ends up spinning (docs/design.md, "Force limit")."""
    kw = dict(f_max=30.0, action_mode="normalized")
    prot = _run("baseline", 1, 15.0, seed=0, **kw)
    raw = _run("baseline", 1, 15.0, seed=0, policy_kw={"anti_windup": False}, **kw)
    assert prot["policy"].stats["frozen"] > 0
    assert prot["theta"].max() < 20.0
    assert np.abs(prot["eth"]).max() < 0.5
    assert prot["ep"][600:].max() < 0.02
    assert raw["theta"].max() > 10 * prot["theta"].max()
    assert np.abs(raw["eth"]).max() > 2 * np.pi  # spun at least a full turn


def test_batched_core_and_single_env_dict_interface():
    from coop_env import parallel_env

    B = 8
    cfg = dict(task="circle", preset="pressure")  # default: normalised actions, f_max = 30
    core = CoopPushCore(B, **cfg)
    obs = core.reset(seed=5)
    pol = make_policy("baseline", core.cfg, B)
    env = parallel_env(**cfg)
    eobs, _ = env.reset(seed=5)
    single = make_policy("baseline", env.cfg)
    for _ in range(40):
        a = pol.act_batch(obs, core.state())
        assert a.shape == (B, 3, 2) and np.all(np.abs(a) <= 1.0)
        ad = single.act(eobs, env.state())
        assert set(ad) == set(env.agents)
        for i, ag in enumerate(env.agents):
            assert env.action_space(ag).contains(ad[ag])
            np.testing.assert_allclose(ad[ag], a[0, i], atol=1e-5)  # env 0 == the single env
        obs, *_ = core.step(a)
        eobs, *_ = env.step(ad)
    assert np.abs(pol.controller.theta[3]).max() > 0
    pol.reset(env_ids=[3])
    assert np.all(pol.controller.theta[3] == 0) and np.abs(pol.controller.theta[2]).max() > 0


def test_action_mapping_inverts_the_core():
    core = CoopPushCore(2, task="paper", preset="none", termination=None)
    core.reset(seed=0)
    pol = make_policy("pd-lp", core.cfg, 2)
    pol.act_batch(None, core.state())
    f = pol.last_forces
    assert np.all(f[..., 0] <= 30.0 + 1e-9)
    np.testing.assert_allclose(core.action_to_forces(pol.forces_to_actions(f)), f, atol=1e-9)


def test_oracle_and_qp():
    with pytest.raises(ValueError, match="core="):
        make_policy("oracle", make_config(**_paper_cfg()))
    assert policy_requirements("oracle").needs_core
    assert not policy_requirements("baseline").reads_hidden_friction
    assert set(POLICY_NAMES) == {"baseline", "pd-lp", "oracle", "qp"}
    with pytest.raises(ValueError, match="policy name"):
        make_policy("lqr", make_config(**_paper_cfg()))
    # one registry: each entry builds its class and says what it reads
    specs = {n: policy_requirements(n) for n in POLICY_NAMES}
    assert [s.adaptive for s in specs.values()] == [True, False, False, True]
    assert [s.coordination for s in specs.values()] == ["minimax", "minimax", "minimax", "qp"]
    assert all(type(make_policy(n, core=CoopPushCore(1))).name == n for n in POLICY_NAMES)
    k = 600
    orc = _run("oracle", 2, 7.0, seed=1, preset="hard")
    pd = _run("pd-lp", 2, 7.0, seed=1, preset="hard")
    assert orc["policy"].name == "oracle" and orc["policy"].spec.needs_core
    assert orc["ep"][k:].max() < 0.2 * pd["ep"][k:].max()
    # qp: same wrench reached, larger worst normal force, smaller sum of squares
    core = CoopPushCore(4, **_paper_cfg())
    core.reset(seed=2)
    s = core.state()
    lp, qp = make_policy("baseline", core.cfg, 4), make_policy("qp", core.cfg, 4)
    lp.act_batch(None, s)
    qp.act_batch(None, s)
    np.testing.assert_allclose(lp.last_wrench, qp.last_wrench)
    G = grasp_matrix(core.W, s[:, 2].astype(float))
    for p in (lp, qp):
        assert np.all(p.last_result.reachable)
        np.testing.assert_allclose(np.einsum("bij,bj->bi", G, p.last_forces.reshape(4, -1)),
                                   p.last_wrench, rtol=1e-6, atol=1e-6)
    assert np.all(lp.last_forces[..., 0].max(1) <= qp.last_forces[..., 0].max(1) + 1e-6)
    assert np.all((lp.last_forces**2).sum((1, 2)) >= (qp.last_forces**2).sum((1, 2)) - 1e-6)


def test_oracle_gets_the_object_moving_from_rest():
    """``hold`` starts at rest. The oracle's friction feedforward, taken at the mean twist of the
    coming step, breaks stiction at once, and the oracle then tracks the first 1.5 s of the move
    better than the planner. (Taken at the current twist, zero at rest, it left the object stuck for
    up to 1.2 s and the oracle tracked `hold` 1.2x worse than the planner.)"""
    cfg = make_config(task="hold", preset="pressure")
    B, n = 8, 150
    rms, first = {}, {}
    for name in ("baseline", "oracle"):
        core = CoopPushCore(B, config=cfg)
        obs = core.reset(seed=0)
        pol = make_policy(name, cfg, B, core=core)
        pol.reset()
        ep, speed = np.zeros((n, B)), np.zeros((n, B))
        for k in range(n):
            obs, _, _, _, info = core.step(pol.act_batch(obs, core.state()))
            ep[k], speed[k] = info["pos_err"], np.hypot(core.v[:, 0], core.v[:, 1])
        rms[name] = np.sqrt((ep**2).mean(axis=0))
        first[name] = np.argmax(speed > 1e-4, axis=0)
    assert np.all(first["oracle"] <= 1), first
    assert rms["oracle"].mean() < 0.95 * rms["baseline"].mean(), rms


@pytest.mark.parametrize("action_mode", ["normalized", "force"])
def test_oracle_plans_only_forces_the_action_space_applies(action_mode):
    """With finger friction above the nominal (``hard``'s ``mu_f_scale`` > 1) the normalised actions
    only reach the nominal cone: the oracle's LP must plan inside it, so that every planned force is
    the force the simulator applies."""
    from coop_env.layout import actions_to_forces, reachable_mu

    core = CoopPushCore(2, config=make_config(task="circle", preset="hard", action_mode=action_mode))
    obs = core.reset(seed=3, options={"mu_f_scale": np.array([1.3, 0.7])})
    cap = reachable_mu(core.cfg, core.mu_f_true)
    if action_mode == "normalized":
        np.testing.assert_allclose(cap, [core.cfg.mu_f, 0.7 * core.cfg.mu_f])
    else:
        np.testing.assert_allclose(cap, core.mu_f_true)
    pol = make_policy("oracle", core.cfg, 2, core=core)
    pol.reset(None)
    for _ in range(100):
        a = pol.act_batch(obs, core.state())
        applied = actions_to_forces(a, core.cfg, mu_true=core.mu_f_true[:, None])
        np.testing.assert_allclose(applied, pol.last_forces, atol=1e-6)
        obs, *_ = core.step(a)


def test_four_fingers_without_redesign():
    """The coordination level scales to more fingers with the same wrench controller (Sec. V)."""
    contacts = [{"edge": 2, "s": 1 / 3}, {"edge": 1, "s": 2 / 3}, {"edge": 0, "s": 0.3},
                {"edge": 0, "s": 0.7}]
    core = CoopPushCore(2, task="circle", preset="pressure", contacts=contacts)
    obs = core.reset(seed=1)
    pol = make_policy("baseline", core.cfg, 2)
    for _ in range(300):
        a = pol.act_batch(obs, core.state())
        assert a.shape == (2, 4, 2)
        obs, _, _, _, info = core.step(a)
    assert info["pos_err"].max() < 0.01 and np.abs(info["theta_err"]).max() < 0.05
