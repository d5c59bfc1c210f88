"""CAPS's temporal smoothness term for the LSTM policies (``TrainConfig.smooth_coef``): the mean
squared change of the actor's mean action between consecutive steps, added to sb3-contrib's loss."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch as th

from coop_env import CoopPushCore, make_config
from train.config.methods import method
from train.config.settings import TrainConfig
from train.learners.frameworks import load_policy
from train.learners.process import training_threads
from train.learners.sb3.networks import LstmPolicy, add_to_loss, policy_class, policy_kwargs, temporal_smoothness
from train.learners.sb3.training import train
from train.learners.sb3.venvs import build_training_venv

CFG = make_config(task="circle", preset="pressure", max_cycles=24)


def test_temporal_smoothness_skips_padding_and_sequence_joins():
    # two sequences padded to 3 steps: [0, 1, 3] and [10, 20, pad]; 1-d actions
    mu = th.tensor([[0.0], [1.0], [3.0], [10.0], [20.0], [99.0]])
    mask = th.tensor([True, True, True, True, True, False])
    # pairs (0,1), (1,3), (10,20): squared steps 1, 4, 100; never 3 -> 10 nor 20 -> 99
    assert float(temporal_smoothness(mu, mask, 2)) == pytest.approx((1 + 4 + 100) / 3)
    two = th.tensor([[0.0, 1.0], [3.0, 5.0]])
    assert float(temporal_smoothness(two, th.tensor([True, True]), 1)) == pytest.approx(9 + 16)
    assert float(temporal_smoothness(two, th.tensor([True, False]), 1)) == 0.0


def test_add_to_loss_adds_the_term_to_the_loss_its_input_enters():
    g = th.Generator().manual_seed(0)
    w = th.randn(5, requires_grad=True, generator=g)
    x, y = th.randn(4, 5, generator=g), th.randn(4, generator=g)

    def grads(inject: bool) -> th.Tensor:
        w.grad = None
        values = x @ w
        term = 0.7 * w.square().sum()
        out = add_to_loss(values, term) if inject else values
        loss = ((out - y) ** 2).mean() + (0.0 if inject else term)
        loss.backward()
        return w.grad.clone()

    th.testing.assert_close(grads(True), grads(False))
    with th.no_grad():
        np.testing.assert_array_equal(add_to_loss(x @ w, w.sum()).numpy(), (x @ w).numpy())


def _policy(smooth_coef: float) -> LstmPolicy:
    tc = TrainConfig(**{**method("centralized-lstm").fields(), "n_envs": 2, "net_arch": [8], "lstm_hidden_size": 4,
                        "smooth_coef": smooth_coef})
    venv0, _ = build_training_venv(CFG, tc, 0)
    th.manual_seed(0)
    return policy_class(venv0.layout, True)(venv0.layout.observation_space, venv0.layout.action_space,
                                            lambda _: 1e-3, **policy_kwargs(tc, venv0.layout))


def test_policy_update_gradient_is_the_loss_plus_the_weighted_term():
    """With a minibatch mask set, evaluate_actions' values carry smooth_coef * smoothness of its mean
    actions into whatever loss they enter; without one (outside an update) nothing is added."""
    pol = _policy(2.5)
    n_seq, L = 3, 4
    obs = th.randn(n_seq * L, pol.observation_space.shape[0], generator=th.Generator().manual_seed(1))
    acts = th.zeros(n_seq * L, pol.action_space.shape[0])
    states = pol.lstm_hidden_state_shape[0], n_seq, pol.lstm_hidden_state_shape[2]
    from sb3_contrib.common.recurrent.type_aliases import RNNStates
    lstm = RNNStates((th.zeros(states), th.zeros(states)), (th.zeros(states), th.zeros(states)))
    starts = th.zeros(n_seq * L)
    starts[::L] = 1.0
    mask = th.ones(n_seq * L, dtype=th.bool)
    mask[-1] = False

    def grads(with_mask: bool) -> list[th.Tensor]:
        pol.zero_grad()
        pol.minibatch_mask = mask if with_mask else None
        values, log_prob, _ = pol.evaluate_actions(obs, acts, lstm, starts)
        loss = values.square().mean() + log_prob.mean()
        if not with_mask:
            loss = loss + 2.5 * temporal_smoothness(pol._mean_actions, mask, n_seq)
        loss.backward()
        return [p.grad.clone() for p in pol.parameters() if p.grad is not None]

    for a, b in zip(grads(True), grads(False), strict=True):
        th.testing.assert_close(a, b)
    assert pol.last_smoothness > 0


@pytest.mark.parametrize("bad, match", [(dict(smooth_coef=-1.0), "smooth_coef"),
                                        (dict(smooth_coef=float("nan")), "smooth_coef"),
                                        (dict(smooth_coef=1.0, recurrent=False, fast_update=True), "recurrent")])
def test_bad_smooth_coef_is_refused_naming_it(bad, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig(**{**method("centralized-lstm").fields(), **bad}).validate()


def _chatter(run, steps: int = 24) -> float:
    """Mean squared change of the loaded policy's actions from step to step, 4 fresh envs."""
    pol = load_policy(run, CFG, num_envs=4)
    core = CoopPushCore(4, config=CFG)
    obs = core.reset(seed=7)
    acts = []
    for _ in range(steps):
        a = pol.act_batch(obs, core.state())
        acts.append(a)
        obs = core.step(a)[0]
    return float(np.square(np.diff(np.array(acts), axis=0)).sum(axis=(2, 3)).mean())


def test_training_with_the_term_changes_actions_less(tmp_path):
    """Same seed and budget: the run trained with a large smooth_coef acts more smoothly than without,
    and its config.json, network and label keep the setting."""
    base = dict(**method("centralized-lstm").fields(), seed=0, timesteps=2048, n_envs=8, n_steps=32,
                n_minibatches=2, n_epochs=4, eval_freq=0, net_arch=[16, 16], lstm_hidden_size=8,
                learning_rate=3e-3)
    with training_threads(1, 1):
        for c in (0.0, 50.0):
            train(CFG, TrainConfig(**base, smooth_coef=c), tmp_path / f"c{c:g}", progress_bar=False, verbose=0)
    smooth, rough = _chatter(tmp_path / "c50"), _chatter(tmp_path / "c0")
    assert smooth < 0.5 * rough
    pol = load_policy(tmp_path / "c50", CFG, num_envs=1)
    assert pol.net.smooth_coef == 50.0
    meta = json.loads((tmp_path / "c50" / "config.json").read_text())
    assert method("centralized-lstm").label(meta["env_config"], meta["training"]) == "centralized-lstm-smooth50"
