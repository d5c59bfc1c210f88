"""Learned policies: the CTDE actor-critic for SB3 and trained runs loaded back as batched policies.

CTDE (centralized training, decentralized execution; MAPPO, Yu et al. 2022): in ``--mode ctde``
each slot observation is ``[own observation (18 + N), global state core.state() (16 + 2 N)]``
(:mod:`train.sb3_vec`). :class:`CTDEPolicy` is an SB3 ``ActorCriticPolicy`` on SB3's
``share_features_extractor=False`` path with two different extractors: the actor's
(:class:`SliceExtractor`) keeps only the own observation, the critic's (``FlattenExtractor``)
reads the whole slot observation. At execution time the actor therefore depends only on the
agent's own observation; the global state is used by the value function during training only.

A trained run directory (written by :mod:`train.ppo`) loads back with :func:`load_policy` as a
policy with the interface of ``baselines.policy``: ``reset(env_ids)``, ``act_batch(obs, state)``
and ``act(observations, state)``, deterministic actions (the Gaussian mean, clipped to [-1, 1]).
Loading reads ``config.json`` with ``json.load`` and the network weights from ``model.zip``
with ``torch.load(weights_only=True)`` (SB3's ``load_from_zip_file(load_data=False)``), and the
observation-normalisation statistics from ``normalization.npz`` with ``allow_pickle=False``:
nothing in a checkpoint is unpickled or executed. The files come from the run's last complete
checkpoint (:func:`train.checkpoint.latest`: weights and statistics of the same step).

An RLlib run directory (written by :mod:`train.rllib`, ``"framework": "rllib"`` in its
``config.json``) loads through :func:`train.rllib.load_rllib_policy` instead: RLlib's
``RLModule.from_checkpoint`` unpickles, so only trusted RLlib checkpoints may be loaded (a
warning says so on every load).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from coop_env import CoopPushCore, EnvConfig, make_config
from coop_env.layout import agent_names, obs_layout, state_layout

__all__ = ["SliceExtractor", "CTDEPolicy", "TrainedPolicy", "load_policy", "config_diff",
           "ACTIVATIONS", "build_sb3_policy", "slot_observations"]

#: activation names stored in config.json
ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}
#: configuration keys that do not change the task (ignored when comparing configurations)
IGNORED_CONFIG_KEYS = ("render_mode", "render_pressure")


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
    observation (``18 + N``). Always ``share_features_extractor=False``.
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


def slot_observations(mode: str, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Core observations (B, N, D) and state (B, S) -> SB3 slot observations for ``mode``."""
    B, N, D = obs.shape
    if mode == "centralized":
        return obs.reshape(B, N * D).astype(np.float32)
    if mode == "shared":
        return obs.reshape(B * N, D).astype(np.float32)
    if mode == "ctde":
        out = np.empty((B, N, D + state.shape[1]), dtype=np.float32)
        out[:, :, :D] = obs
        out[:, :, D:] = state[:, None, :]
        return out.reshape(B * N, -1)
    raise ValueError(f"mode must be shared, centralized or ctde, got {mode!r}")


def build_sb3_policy(mode: str, observation_space: spaces.Box, action_space: spaces.Box,
                     net_arch: list[int], activation: str, log_std_init: float,
                     actor_obs_dim: int) -> ActorCriticPolicy:
    """The policy network of a run, built from its JSON training config (for loading)."""
    kw = dict(net_arch=dict(pi=list(net_arch), vf=list(net_arch)),
              activation_fn=ACTIVATIONS[activation], log_std_init=log_std_init)
    if mode == "ctde":
        return CTDEPolicy(observation_space, action_space, lambda _: 0.0,
                          actor_obs_dim=actor_obs_dim, **kw)
    return ActorCriticPolicy(observation_space, action_space, lambda _: 0.0, **kw)


def _normalise_config(d: dict[str, Any]) -> dict[str, Any]:
    d = json.loads(json.dumps(d))
    for k in IGNORED_CONFIG_KEYS:
        d.pop(k, None)
    return d


def config_diff(a: dict[str, Any], b: dict[str, Any], ignore: tuple[str, ...] = ()) -> list[str]:
    """Sorted keys whose values differ between two ``cfg.to_dict()`` dictionaries (ignoring
    rendering options and the keys in ``ignore``)."""
    a, b = _normalise_config(a), _normalise_config(b)
    return sorted(k for k in set(a) | set(b)
                  if k not in ignore and not _same(a.get(k), b.get(k)))


def _same(x: Any, y: Any) -> bool:
    """Equal, with numbers compared to 1e-9 relative (geometry is recomputed on loading)."""
    if isinstance(x, dict) and isinstance(y, dict):
        return set(x) == set(y) and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_same(u, v) for u, v in zip(x, y, strict=True))
    num = (int, float)
    if isinstance(x, num) and isinstance(y, num) and not isinstance(x, bool) \
            and not isinstance(y, bool):
        return bool(np.isclose(x, y, rtol=1e-9, atol=1e-12))
    return x == y


class TrainedPolicy:
    """A learned policy as a batched policy (``act_batch(obs, state) -> actions (B, N, 2)``).

    Arguments: the SB3 policy network, observation-normalisation statistics (``obs_mean``,
    ``obs_var``, ``clip_obs``, ``epsilon``; ``None`` for no normalisation), ``mode``, residual
    settings, the env config, the batch size and (for residual) the core the base policy may read.
    """

    def __init__(self, net: ActorCriticPolicy, mode: str, config: EnvConfig, num_envs: int = 1,
                 obs_norm: dict[str, Any] | None = None, residual: bool = False,
                 residual_scale: float = 0.5, core: CoopPushCore | None = None,
                 base_policy: Any = None, name: str = "learned"):
        self.net = net
        self.mode = mode
        self.config = config
        self.num_envs = int(num_envs)
        self.n_agents = config.n_fingers
        self.agents = agent_names(self.n_agents)
        self.obs_norm = obs_norm
        self.residual = bool(residual)
        self.residual_scale = float(residual_scale)
        self.name = name
        self.base_policy = base_policy
        if self.residual and self.base_policy is None:
            from .sb3_vec import make_baseline_policy

            self.base_policy = make_baseline_policy(config, self.num_envs, core=core)

    def reset(self, env_ids: Any = None) -> None:
        if self.base_policy is not None:
            self.base_policy.reset(env_ids)

    def normalise(self, x: np.ndarray) -> np.ndarray:
        if self.obs_norm is None:
            return x
        n = self.obs_norm
        return np.clip((x - n["obs_mean"]) / np.sqrt(n["obs_var"] + n["epsilon"]),
                       -n["clip_obs"], n["clip_obs"]).astype(np.float32)

    def act_batch(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Deterministic actions (B, N, 2) for observations (B, N, 18 + N) and states (B, S)."""
        obs = np.asarray(obs, dtype=np.float32)
        state = np.asarray(state, dtype=np.float32)
        B, N = obs.shape[:2]
        x = self.normalise(slot_observations(self.mode, obs, state))
        with th.no_grad():
            a = self.net._predict(th.as_tensor(x), deterministic=True).cpu().numpy()
        a = np.clip(a, -1.0, 1.0).reshape(B, N, 2).astype(float)
        if self.residual:
            base = np.asarray(self.base_policy.act_batch(obs, state), dtype=float)
            a = np.clip(base + self.residual_scale * a, -1.0, 1.0)
        return a

    def act(self, observations: dict[str, np.ndarray], state: np.ndarray) -> dict[str, np.ndarray]:
        """Single environment: ``{agent: obs}`` and state (S,) -> ``{agent: action (2,)}``."""
        obs = np.stack([observations[a] for a in self.agents])[None]
        acts = self.act_batch(obs, np.asarray(state)[None])[0]
        return {a: acts[i] for i, a in enumerate(self.agents)}


def read_run_config(run_dir: str | Path) -> dict[str, Any]:
    """``config.json`` of a run directory (plain JSON)."""
    from .checkpoint import read_meta

    return read_meta(run_dir)


def load_policy(run_dir: str | Path, config: EnvConfig | None = None, num_envs: int = 1,
                core: CoopPushCore | None = None, base_policy: Any = None,
                ignore_reward: bool = False) -> TrainedPolicy:
    """Load a trained run as a batched policy.

    ``config``: the env configuration the policy is asked to act in; a checkpoint trained on a
    different configuration is refused with ``ValueError`` naming the differing keys. ``None``
    uses the run's own configuration (see ``policy.config``). ``ignore_reward=True`` accepts a
    run trained with other ``reward_weights`` (same dynamics and observations; for comparing
    reward designs on the same episodes).
    """
    from .checkpoint import latest

    run_dir = Path(run_dir)
    meta, ckpt = latest(run_dir)  # the last complete checkpoint: weights and statistics of one step
    saved = meta["env_config"]
    if config is None:
        config = make_config(**saved)
    else:
        diff = config_diff(saved, config.to_dict(),
                           ignore=("reward_weights",) if ignore_reward else ())
        if diff:
            detail = ", ".join(f"{k}: trained {saved.get(k)!r} vs asked "
                               f"{config.to_dict().get(k)!r}" for k in diff)
            raise ValueError(f"checkpoint {run_dir} was trained on a different env config; "
                             f"differing keys {diff} ({detail})")
    tc = meta["training"]
    if tc.get("framework") == "rllib":
        from .rllib import load_rllib_policy

        return load_rllib_policy(meta, ckpt, config, num_envs, name=meta.get("name", run_dir.name))
    mode = tc["mode"]
    N = config.n_fingers
    obs_dim, state_dim = obs_layout(N, config.memory).dim, state_layout(N, config.memory).dim
    odim = {"shared": obs_dim, "centralized": N * obs_dim, "ctde": obs_dim + state_dim}[mode]
    from .wrench import action_dim, make_trained_policy  # finger actions or the learned wrench

    adim = action_dim(tc, N)
    obs_space = spaces.Box(-np.inf, np.inf, shape=(odim,), dtype=np.float32)
    act_space = spaces.Box(-1.0, 1.0, shape=(adim,), dtype=np.float32)
    net = build_sb3_policy(mode, obs_space, act_space, tc["net_arch"], tc["activation"],
                           tc["log_std_init"], obs_dim)
    _, params, _ = load_from_zip_file(ckpt / "model.zip", device="cpu", load_data=False)
    net.load_state_dict(params["policy"])
    net.set_training_mode(False)
    obs_norm = None
    npz = ckpt / "normalization.npz"
    if tc.get("norm_obs", True):
        with np.load(npz, allow_pickle=False) as z:
            obs_norm = {"obs_mean": z["obs_mean"], "obs_var": z["obs_var"],
                        "clip_obs": float(z["clip_obs"]), "epsilon": float(z["epsilon"])}
    return make_trained_policy(net, tc, config, num_envs, obs_norm, core=core, base_policy=base_policy,
                               name=meta.get("name", run_dir.name))
