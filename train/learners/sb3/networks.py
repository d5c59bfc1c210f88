"""The SB3 policy networks: MLP actor-critics, the CTDE actor-critic, and the LSTM actor-critic.

CTDE (centralized training, decentralized execution; MAPPO, Yu et al. 2022): in ``--mode ctde``
each slot observation is ``[own observation, the critic's part of the global state]``
(:class:`train.learners.sb3.layout.SlotLayout`; by default every finger's last applied forces,
``critic_state``). :class:`CTDEPolicy` is an SB3
``ActorCriticPolicy`` on SB3's ``share_features_extractor=False`` path with two different
extractors: the actor's (:class:`SliceExtractor`) keeps only the own observation, the critic's
(``FlattenExtractor``) reads the whole slot observation. At execution time the actor therefore
depends only on the agent's own observation; the global state is used by the value function during
training only. What the critic reads matters: the whole state (``critic_state="state"``) adds the
world-frame pose and reference and the time, which the value does not depend on (the observation
already holds the errors and the reference in the object frame), and with them the actor learned
far slower than ``shared``'s (docs/results.md, "The centralized critic").

``recurrent`` runs use sb3-contrib's ``MlpLstmPolicy`` (:class:`LstmPolicy`; :mod:`train.learners.sb3.recurrent`);
in ``ctde`` mode :class:`CTDELstmPolicy`, whose actor LSTM reads the own observation and critic LSTM the
slot observation.

:func:`policy_kwargs` is the one description of a run's network (from its training settings), used
to train it, to rebuild it when a run is loaded (:func:`build_sb3_policy`) and in the rollout worker.
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from sb3_contrib.ppo_recurrent import MlpLstmPolicy
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from train.config.settings import TrainConfig
from train.learners.sb3.layout import SlotLayout

__all__ = ["SliceExtractor", "CTDEPolicy", "LstmPolicy", "CTDELstmPolicy", "ACTIVATION_MODULES", "policy_kwargs",
           "policy_class", "build_sb3_policy", "temporal_smoothness", "add_to_loss"]

#: the torch module of each activation name stored in config.json
ACTIVATION_MODULES: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


class SliceExtractor(BaseFeaturesExtractor):
    """Features = the first ``stop`` entries of a flat observation (the agent's own observation)."""

    def __init__(self, observation_space: spaces.Box, stop: int):
        if not 0 < stop <= observation_space.shape[0]:
            raise ValueError(f"stop must be in [1, {observation_space.shape[0]}], got {stop}")
        super().__init__(observation_space, features_dim=int(stop))
        self.stop = int(stop)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return observations[:, : self.stop]


class _CTDEMlp(nn.Module):
    """Separate actor and critic MLPs with different input sizes (SB3's ``MlpExtractor`` takes
    one feature size for both)."""

    def __init__(self, actor_dim: int, critic_dim: int, net_arch: Any, activation_fn: type[nn.Module]):
        super().__init__()
        if isinstance(net_arch, dict):
            pi_arch, vf_arch = list(net_arch.get("pi", [])), list(net_arch.get("vf", []))
        else:
            pi_arch = vf_arch = list(net_arch or [])

        def mlp(d: int, arch: list[int]) -> tuple[nn.Module, int]:
            layers: list[nn.Module] = []
            for h in arch:
                layers += [nn.Linear(d, h), activation_fn()]
                d = h
            return nn.Sequential(*layers), d

        self.policy_net, self.latent_dim_pi = mlp(actor_dim, pi_arch)
        self.value_net, self.latent_dim_vf = mlp(critic_dim, vf_arch)

    def forward(self, features: tuple[th.Tensor, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
        return self.forward_actor(features[0]), self.forward_critic(features[1])

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)


class CTDEPolicy(ActorCriticPolicy):
    """Decentralised actor on the own observation, centralized critic on ``[own obs, state]``.

    ``actor_obs_dim`` is the length of the own observation at the start of the slot
    observation (:attr:`SlotLayout.actor_obs_dim`). Always ``share_features_extractor=False``.
    """

    def __init__(self, observation_space: spaces.Box, action_space: spaces.Box, lr_schedule,
                 actor_obs_dim: int, **kwargs: Any):
        kwargs["share_features_extractor"] = False
        self.actor_obs_dim = int(actor_obs_dim)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build(self, lr_schedule) -> None:
        # actor: the slice; critic: the default FlattenExtractor made by the parent constructor
        self.features_extractor = SliceExtractor(self.observation_space, self.actor_obs_dim)
        self.pi_features_extractor = self.features_extractor
        self.features_dim = self.actor_obs_dim
        super()._build(lr_schedule)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = _CTDEMlp(self.actor_obs_dim, self.vf_features_extractor.features_dim,
                                      self.net_arch, self.activation_fn)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_obs_dim"] = self.actor_obs_dim
        return data


def temporal_smoothness(mean_actions: th.Tensor, mask: th.Tensor, n_seq: int) -> th.Tensor:
    """CAPS's temporal term (Mysore et al. 2021, squared): the mean over the consecutive valid steps
    of each sequence of ``||mu_t+1 - mu_t||^2``; ``mean_actions`` (n_seq * L, A) and ``mask`` (n_seq *
    L,) in sb3-contrib's padded sequence layout (row ``i * L + t``: step ``t`` of sequence ``i``)."""
    mu = mean_actions.reshape(n_seq, -1, mean_actions.shape[-1])
    valid = mask.reshape(n_seq, -1)
    pairs = valid[:, 1:] & valid[:, :-1]
    if not bool(pairs.any()):
        return mu.sum() * 0.0
    return (mu[:, 1:] - mu[:, :-1]).square().sum(-1)[pairs].mean()


class _AddToLoss(th.autograd.Function):
    """Identity on ``x`` whose backward also sends a gradient of 1 to ``term``: the loss ``x``
    enters (once) gains ``term``, so a term joins sb3-contrib's PPO loss without rewriting its
    ``train``."""

    @staticmethod
    def forward(ctx, x: th.Tensor, term: th.Tensor) -> th.Tensor:
        ctx.term_shape = term.shape
        return x.clone()

    @staticmethod
    def backward(ctx, grad: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return grad, grad.new_ones(ctx.term_shape)


def add_to_loss(x: th.Tensor, term: th.Tensor) -> th.Tensor:
    """``x``, through which ``term`` is added to the loss ``x`` enters once (:class:`_AddToLoss`)."""
    return _AddToLoss.apply(x, term)


class LstmPolicy(MlpLstmPolicy):
    """sb3-contrib's ``MlpLstmPolicy`` with the LSTM run over each whole sequence in one call, and
    CAPS's temporal smoothness term (``smooth_coef``).

    sb3-contrib's recurrent rollout buffer cuts a minibatch into sequences at episode starts, so a
    sequence starts an episode at its first step only; zeroing the initial state of those sequences
    and running the LSTM over the sequence at once computes what sb3-contrib's ``_process_sequence``
    computes with its loop over the steps (taken whenever a start is anywhere in the minibatch),
    equal up to float32 rounding (``tests/test_recurrent.py``), in half the time (the updates of
    ``centralized-lstm`` with the default recipe measured 1.9x faster on the 2-vCPU AMD EPYC). A
    start later in a sequence (not from that buffer) goes through sb3-contrib's loop.

    ``smooth_coef > 0``: while :class:`train.learners.sb3.recurrent.RecurrentLeanPPO` updates, it
    sets ``minibatch_mask`` (the padded minibatch's mask) and each ``evaluate_actions`` adds
    ``smooth_coef * temporal_smoothness`` of its mean actions to the loss through the values (the
    value loss is where they enter sb3-contrib's loss, once): the update's gradient is that of
    sb3-contrib's loss plus that term, clipped together."""

    def __init__(self, *args: Any, smooth_coef: float = 0.0, **kwargs: Any):
        self.smooth_coef = float(smooth_coef)
        #: the mask of the minibatch being updated (set by the trainer; None outside an update)
        self.minibatch_mask: th.Tensor | None = None
        #: the smoothness term of the last minibatch (for the logs)
        self.last_smoothness: float | None = None
        super().__init__(*args, **kwargs)

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor):
        dist = super()._get_action_dist_from_latent(latent_pi)
        self._mean_actions = dist.distribution.mean
        return dist

    def evaluate_actions(self, obs: th.Tensor, actions: th.Tensor, lstm_states, episode_starts: th.Tensor):
        values, log_prob, entropy = super().evaluate_actions(obs, actions, lstm_states, episode_starts)
        if self.smooth_coef and self.minibatch_mask is not None:
            term = temporal_smoothness(self._mean_actions, self.minibatch_mask, lstm_states.pi[0].shape[1])
            self.last_smoothness = float(term.detach())
            values = add_to_loss(values, self.smooth_coef * term)
        return values, log_prob, entropy

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        if self.smooth_coef:
            data["smooth_coef"] = self.smooth_coef
        return data

    @staticmethod
    def _process_sequence(features: th.Tensor, lstm_states: tuple[th.Tensor, th.Tensor],
                          episode_starts: th.Tensor, lstm: nn.LSTM) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        n_seq = lstm_states[0].shape[1]
        starts = episode_starts.reshape((n_seq, -1))
        if starts.shape[1] > 1 and bool(starts[:, 1:].any()):
            return MlpLstmPolicy._process_sequence(features, lstm_states, episode_starts, lstm)
        keep = (1.0 - starts[:, 0]).view(1, n_seq, 1)
        sequence = features.reshape((n_seq, -1, lstm.input_size)).swapaxes(0, 1)
        out, states = lstm(sequence, (keep * lstm_states[0], keep * lstm_states[1]))
        return th.flatten(out.transpose(0, 1), start_dim=0, end_dim=1), states


class CTDELstmPolicy(LstmPolicy):
    """:class:`LstmPolicy` for ``ctde`` (MAPPO with recurrent networks, Yu et al. 2022): the actor's
    LSTM reads the first ``actor_obs_dim`` entries of the slot observation (the agent's own
    observation, :class:`SliceExtractor`), the critic's LSTM all of it (``[own observation, the
    critic's part of the state]``). Always ``share_features_extractor=False``."""

    def __init__(self, observation_space: spaces.Box, action_space: spaces.Box, lr_schedule,
                 actor_obs_dim: int, **kwargs: Any):
        kwargs["share_features_extractor"] = False
        self.actor_obs_dim = int(actor_obs_dim)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        # sb3-contrib sizes both LSTMs by the (shared) features size: the actor's is rebuilt on its slice
        self.features_extractor = self.pi_features_extractor = SliceExtractor(observation_space, self.actor_obs_dim)
        self.lstm_actor = nn.LSTM(self.actor_obs_dim, self.lstm_actor.hidden_size,
                                  num_layers=self.lstm_actor.num_layers, **self.lstm_kwargs)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_obs_dim"] = self.actor_obs_dim
        return data


def policy_kwargs(tc: TrainConfig, layout: SlotLayout) -> dict[str, Any]:
    """The SB3 ``policy_kwargs`` of a run: separate actor and critic MLPs of ``tc.net_arch``, its
    activation and initial log standard deviation (and the CTDE actor's input size; with
    ``recurrent``, the size of the actor's and the critic's own one-layer LSTMs that the MLPs follow)."""
    kw: dict[str, Any] = dict(net_arch=dict(pi=list(tc.net_arch), vf=list(tc.net_arch)),
                              activation_fn=ACTIVATION_MODULES[tc.activation], log_std_init=tc.log_std)
    if layout.mode == "ctde":
        kw["actor_obs_dim"] = layout.actor_obs_dim
    if tc.recurrent:
        kw.update(lstm_hidden_size=tc.lstm_hidden_size, n_lstm_layers=1, shared_lstm=False, enable_critic_lstm=True)
        if tc.smooth_coef:
            kw["smooth_coef"] = tc.smooth_coef
    return kw


def policy_class(layout: SlotLayout, recurrent: bool = False) -> type[ActorCriticPolicy]:
    """SB3's ``ActorCriticPolicy`` (SB3's ``"MlpPolicy"``), :class:`CTDEPolicy` for ``ctde``, or
    with ``recurrent`` :class:`LstmPolicy` (sb3-contrib's ``MlpLstmPolicy``; :class:`CTDELstmPolicy`
    for ``ctde``; the modes it runs in,
    ``RECURRENT_MODES``, are checked once, by :meth:`TrainConfig.validate`)."""
    if recurrent:
        return CTDELstmPolicy if layout.mode == "ctde" else LstmPolicy
    return CTDEPolicy if layout.mode == "ctde" else ActorCriticPolicy


def build_sb3_policy(tc: TrainConfig, layout: SlotLayout) -> ActorCriticPolicy:
    """The policy network of a run, built from its training settings (for loading; the weights
    come from the checkpoint)."""
    return policy_class(layout, tc.recurrent)(layout.observation_space, layout.action_space, lambda _: 0.0,
                                              **policy_kwargs(tc, layout))
