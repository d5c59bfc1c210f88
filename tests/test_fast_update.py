"""The PPO update with its passes written out (train/learners/sb3/fast_update.py) against SB3's own
``PPO.train`` on the same rollout.

Tolerance: after a whole update (every epoch and minibatch) the parameters may differ from SB3's by
float32 rounding only. The two compute the same sums in a different order (numpy's BLAS instead of
torch's and its blocking, the gradient of a weight as ``dZ^T X`` instead of autograd's
``(X^T dZ)^T``, the bias gradients and the gradient norm summed in float64, a tanh within 5 ulp), so
each gradient differs by a few float32 ulp; Adam (eps 1e-5) turns that into steps that differ by
about 1e-7 of the learning rate's scale. ``ATOL`` = 1e-6 is eight times the largest difference
measured over these cases and 1/20 of the smallest parameter movement of the update (checked
below), so a wrong gradient (a sign, a missing term, a wrong minibatch) cannot pass.
"""

import copy

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from coop_env import make_config
from train.config.settings import TrainConfig
from train.learners.sb3 import update_kernels as uk
from train.learners.sb3.fast_update import MlpUpdate, supported, tanh_
from train.learners.sb3.lean_ppo import LeanPPO
from train.learners.sb3.networks import policy_class, policy_kwargs
from train.learners.sb3.vec_env import CoopPushVecEnv

ATOL = 1e-6
CFG = dict(task="circle", preset="pressure", max_cycles=40)
LOGGED = ("train/policy_gradient_loss", "train/value_loss", "train/entropy_loss", "train/clip_fraction",
          "train/approx_kl", "train/loss", "train/std", "train/explained_variance", "train/n_updates")


def _pair(mode="centralized", net_arch=(32, 32), activation="tanh", n_envs=8, n_steps=64,
          critic_state="forces", **ppo):
    """SB3's PPO and LeanPPO on one VecEnv stack, the same weights and optimizer state, and one
    rollout collected by SB3 in both buffers."""
    venv0 = CoopPushVecEnv(n_envs, config=make_config(**CFG), mode=mode, seed=5, critic_state=critic_state)
    venv = VecNormalize(VecMonitor(venv0))
    tc = TrainConfig(mode=mode, activation=activation, critic_state=critic_state)
    kw = {**policy_kwargs(tc, venv0.layout), "optimizer_kwargs": dict(eps=1e-5, fused=True),
          "net_arch": net_arch if isinstance(net_arch, dict) else dict(pi=list(net_arch), vf=list(net_arch))}
    ppo = {"n_steps": n_steps, "batch_size": 128, "n_epochs": 3, "learning_rate": 1e-3, **ppo}
    models = [cls(policy_class(venv0.layout), venv, seed=5, device="cpu", policy_kwargs=kw, **ppo)
              for cls in (PPO, LeanPPO)]
    sb3, lean = models
    lean.policy.load_state_dict(sb3.policy.state_dict())
    for m in models:
        m._setup_learn(10**6, CallbackList([]))
    cb = CallbackList([])
    cb.init_callback(sb3)
    assert sb3.collect_rollouts(sb3.env, cb, sb3.rollout_buffer, n_steps)
    lean.rollout_buffer = copy.deepcopy(sb3.rollout_buffer)
    return sb3, lean


def _update_both(sb3, lean, updates=1):
    """``updates`` updates of each on the same rollout, from the same global numpy stream."""
    rb = copy.deepcopy(lean.rollout_buffer)
    before = [p.detach().clone() for p in sb3.policy.parameters()]
    for k in range(updates):
        np.random.seed(11 + k)
        sb3.train()
        np.random.seed(11 + k)
        lean.train()
        sb3.rollout_buffer, lean.rollout_buffer = copy.deepcopy(rb), copy.deepcopy(rb)
    return before


def _assert_same_update(sb3, lean, before):
    moved = []
    for (name, a), b, p0 in zip(sb3.policy.named_parameters(), lean.policy.parameters(), before, strict=True):
        np.testing.assert_allclose(b.detach().numpy(), a.detach().numpy(), rtol=0, atol=ATOL, err_msg=name)
        moved.append((a.detach() - p0).abs().max().item())
    assert min(moved) > 20 * ATOL  # every parameter moved, by far more than the tolerance
    sa, sl = sb3.policy.optimizer.state_dict()["state"], lean.policy.optimizer.state_dict()["state"]
    for i in sa:
        assert float(sa[i]["step"]) == float(sl[i]["step"])
        np.testing.assert_allclose(sl[i]["exp_avg"].numpy(), sa[i]["exp_avg"].numpy(), rtol=1e-4, atol=1e-7)
    for key in LOGGED:
        np.testing.assert_allclose(lean.logger.name_to_value[key], sb3.logger.name_to_value[key],
                                   rtol=1e-4, atol=1e-6, err_msg=key)


@pytest.mark.parametrize("mode", ["centralized", "shared", "ctde"])
def test_one_update_equals_sb3(mode):
    sb3, lean = _pair(mode)
    assert supported(lean.policy)
    _assert_same_update(sb3, lean, _update_both(sb3, lean))


@pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")
@pytest.mark.parametrize("case", [
    dict(activation="relu", ent_coef=0.01, clip_range_vf=0.1, batch_size=96),  # a short last minibatch
    dict(net_arch=dict(pi=[16], vf=[24, 8]), normalize_advantage=False, vf_coef=0.7, clip_range=0.1),
    dict(net_arch=dict(pi=[16], vf=[]), mode="ctde"),  # a critic without hidden layers
    dict(mode="ctde", critic_state="state"),  # the critic on [own observation, the whole state]
])
def test_one_update_equals_sb3_with_other_settings(case):
    sb3, lean = _pair(**case)
    _assert_same_update(sb3, lean, _update_both(sb3, lean))


def test_three_updates_with_adam_state_equal_sb3():
    sb3, lean = _pair(n_envs=4)
    _assert_same_update(sb3, lean, _update_both(sb3, lean, updates=3))


def test_fast_updates_around_one_of_sb3s_equal_sb3():
    """SB3's update in between (its zero_grad sets every .grad to None) and the fast one again."""
    sb3, lean = _pair(n_envs=4)
    rb = copy.deepcopy(lean.rollout_buffer)
    before = [p.detach().clone() for p in sb3.policy.parameters()]
    for k, fast in enumerate((True, False, True)):
        lean.fast_update = fast
        for m in (sb3, lean):
            np.random.seed(11 + k)
            m.train()
            m.rollout_buffer = copy.deepcopy(rb)
        assert all(p.grad is not None for p in lean.policy.parameters())
    _assert_same_update(sb3, lean, before)


def test_kernels_equal_torch():
    """Each compiled pass against torch on random data: bias + activation, the activation
    derivative with the bias gradient, the gradient clipping."""
    g = th.Generator().manual_seed(0)
    x, b, d = th.randn(64, 48, generator=g) * 3, th.randn(48, generator=g), th.randn(64, 48, generator=g)
    for act, f, atol in ((uk.TANH, th.tanh, 3e-7), (uk.RELU, th.relu, 0.0), (uk.IDENTITY, lambda v: v, 0.0)):
        h = x.clone().numpy()
        uk.bias_act(h, b.numpy(), act)
        np.testing.assert_allclose(h, f(x + b).numpy(), rtol=0, atol=atol)
        y = th.from_numpy(h)
        want = d * (1 - y * y) if act == uk.TANH else (d * (y > 0) if act == uk.RELU else d)
        dh, g_b = d.clone().numpy(), np.empty(48, np.float32)
        uk.act_backward(dh, h, act, g_b)  # 1 - y^2 with one rounding (a fused multiply-add)
        np.testing.assert_allclose(dh, want.numpy(), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(g_b, want.sum(0).numpy(), rtol=1e-5, atol=1e-5)
    for max_norm in (0.5, 1e3):  # clipped, and left alone
        grads = [th.randn(128, 63, generator=g), th.randn(6, generator=g)]
        flat = th.cat([v.reshape(-1) for v in grads])
        ps = [th.nn.Parameter(th.zeros_like(v)) for v in grads]
        for p, v in zip(ps, grads):
            p.grad = v.clone()
        th.nn.utils.clip_grad_norm_(ps, max_norm)
        uk.clip_by_norm(flat.numpy(), max_norm)
        np.testing.assert_allclose(flat.numpy(), th.cat([p.grad.reshape(-1) for p in ps]).numpy(), rtol=1e-6)
        norm = th.linalg.vector_norm(flat).item()
        assert norm == pytest.approx(max_norm, rel=1e-5) if max_norm < 1 else norm > 80  # |grads| ~ 90


def test_kl_early_stop_as_sb3():
    sb3, lean = _pair(target_kl=1e-4, n_epochs=4)
    _update_both(sb3, lean)
    n = sb3.logger.name_to_value["train/n_updates"]
    assert n < 4 and lean.logger.name_to_value["train/n_updates"] == n  # stopped in the same epoch
    for a, b in zip(sb3.policy.parameters(), lean.policy.parameters(), strict=True):
        np.testing.assert_allclose(b.detach().numpy(), a.detach().numpy(), rtol=0, atol=ATOL)


def test_switched_off_runs_sb3s_update():
    sb3, lean = _pair()
    assert supported(lean.policy)
    lean.fast_update = False  # what TrainConfig(fast_update=False) (--no-fast-update) sets
    _update_both(sb3, lean)
    for a, b in zip(sb3.policy.parameters(), lean.policy.parameters(), strict=True):
        assert th.equal(a, b)  # SB3's own arithmetic, bit for bit
    # runs stored before the setting existed were trained, and resume, with SB3's update
    assert TrainConfig().fast_update and not TrainConfig.from_dict({}).fast_update


def test_unsupported_policy_runs_sb3s_update():
    sb3, lean = _pair(use_sde=True)
    assert not supported(lean.policy)
    with pytest.raises(ValueError, match="policy must be"):
        MlpUpdate(lean.policy)
    _update_both(sb3, lean)
    for a, b in zip(sb3.policy.parameters(), lean.policy.parameters(), strict=True):
        assert th.equal(a, b)  # SB3's own arithmetic, bit for bit


def test_tanh_within_5_ulp_and_keeps_nan_and_infinity():
    x = np.concatenate([np.linspace(-12, 12, 200_001), np.geomspace(1e-8, 1, 20_001),
                        -np.geomspace(1e-8, 1, 20_001), [0.0, -0.0, 3e-4, 4e-4, 7.9, 8.0, 1e30]]).astype(np.float32)
    got = tanh_(th.from_numpy(x.copy())).numpy().astype(np.float64)
    exact = np.tanh(x.astype(np.float64))
    ulp = np.spacing(np.abs(exact).astype(np.float32)).astype(np.float64)
    assert np.max(np.abs(got - exact) / ulp) <= 5
    assert np.all(np.abs(got) <= 1)
    special = tanh_(th.tensor([np.nan, np.inf, -np.inf], dtype=th.float32)).numpy()
    assert np.isnan(special[0]) and special[1] == 1 and special[2] == -1
    with pytest.raises(ValueError, match="contiguous float32"):
        tanh_(th.zeros(4, 4).t())
    with pytest.raises(ValueError, match="contiguous float32"):
        tanh_(th.zeros(4, dtype=th.float64))
