"""Gymnasium 1.x ``VectorEnv`` directly on the batched core: B centralized envs in one simulator.

``gymnasium.make_vec("CoopPush-v0", num_envs=B)`` returns it (``vector_entry_point``). It behaves
like ``SyncVectorEnv`` over B :class:`~coop_env.centralized.CoopPushCentralizedEnv` copies, on the
same seeds (``reset(seed=s)`` seeds env ``i`` with ``s + i``; a list gives one seed per env), and
with the same autoreset modes (default next-step, https://farama.org/Vector-Autoreset-Mode), but
steps every environment in one batched call.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .config import EnvConfig, make_config
from .core import CoopPushCore
from .layout import ACTION_DIM, INFO_KEYS
from .views import action_box, as_real_array, observation_box

__all__ = ["CoopPushVectorEnv"]


def _seed_list(seed: Any, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed: a list of seeds must have length num_envs={n}, got {len(seeds)}")
    return seeds


class CoopPushVectorEnv(VectorEnv):
    """B centralized cooperative-pushing envs on one :class:`CoopPushCore` (``num_envs=B``).

    Spaces: ``single_observation_space`` ``Box(-inf, inf, (N obs_dim(N),))`` (``coop_env.layout``),
    ``single_action_space`` ``Box(-1, 1, (2N,))`` (as :class:`CoopPushCentralizedEnv`);
    ``observation_space``/``action_space`` are their batches ``(B, ...)``.

    Arguments: ``num_envs``, ``autoreset_mode`` (``AutoresetMode`` or its value; default
    ``NEXT_STEP``: the step after an episode ends returns the reset observation with reward 0 and
    ignores that env's action), and the configuration keywords of :func:`coop_env.make_config`.

    ``info`` holds arrays ``(B, ...)`` of the per-step metrics (``pos_err``, ``theta_err``,
    ``max_normal``, ``normal_forces``, ``tangential_forces``, ``friction_power``, ``time``) with
    Gymnasium's ``_key`` masks (False for envs that were reset in this call). In ``SAME_STEP`` mode
    finished envs' last observation and info are in ``info["final_obs"]`` / ``info["final_info"]``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 100,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 config: EnvConfig | None = None, **kwargs: Any):
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                             f"got {autoreset_mode!r}") from None
        self.core = CoopPushCore(num_envs=num_envs, config=config if config is not None
                                 else make_config(**kwargs))
        cfg = self.cfg = self.core.cfg
        self.num_envs = B = self.core.num_envs
        n = self.n_fingers = cfg.n_fingers
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / cfg.control_dt,
                         "autoreset_mode": mode}
        self.render_mode = cfg.render_mode
        self.single_observation_space = observation_box(n * self.core.obs_dim)
        self.single_action_space = action_box(cfg, n)
        self.observation_space = batch_space(self.single_observation_space, B)
        self.action_space = batch_space(self.single_action_space, B)
        self._shape = (B, ACTION_DIM * n)
        self._autoreset = np.zeros(B, dtype=bool)
        self._has_reset = False
        self._renderers: dict[int, Any] = {}

    # ------------------------------------------------------------------ reset
    def _reseed(self, seeds: list[int | None], ids: np.ndarray) -> None:
        """Env ``i`` with seed ``s`` gets the generator of a single env reset with ``s``."""
        for i in ids:
            s = seeds[i]
            if s is None:
                continue
            if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
                raise ValueError(f"seed must be a non-negative int or None, got {s!r} for env {i}")
            # same stream as CoopPushCore(num_envs=1).seed(s): SeedSequence(s).spawn(1)[0]
            self.core.seed_envs([int(s)], [int(i)])

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (or those in ``options["reset_mask"]``); ``seed``: ``None`` continues
        each env's stream, an int ``s`` seeds env ``i`` with ``s + i``, a list one seed per env.

        The other ``options`` keys are the core's exact friction parameters of the envs being reset
        (``coop_env.core.FRICTION_OPTIONS``; a value for all of them or one row per reset env, in
        env order); unknown keys raise ``ValueError``."""
        B = self.num_envs
        seeds = _seed_list(seed, B)
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
        friction = dict(options or {})
        mask = friction.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (B,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({B},), "
                                 f"got {mask.dtype} {mask.shape}")
            if not mask.any():
                raise ValueError("options['reset_mask'] must select at least one env")
            ids = np.flatnonzero(mask)
        else:
            ids = np.arange(B)
        self._reseed(seeds, ids)
        obs = self.core.reset(env_ids=ids, options=friction or None)
        self._autoreset[ids] = False
        self._has_reset = True
        for i in ids:
            if i in self._renderers:
                self._renderers[i].reset()
        return obs.reshape(B, -1), {}

    # ------------------------------------------------------------------ step
    def step(self, actions: Any):
        if not self._has_reset:
            raise ValueError("step() called before reset(); call reset() first")
        a = as_real_array(actions, self._shape, "actions")
        B, core = self.num_envs, self.core
        auto = self._autoreset
        if self.autoreset_mode == AutoresetMode.DISABLED and auto.any():
            raise ValueError(f"envs {np.flatnonzero(auto).tolist()} are done; with autoreset "
                             "disabled, reset them with reset(options={'reset_mask': mask})")
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and auto.any():
            # envs awaiting reset are stepped with the batch and reset right after; a non-finite
            # state (a terminal condition) must not reach the physics kernel
            ids = np.flatnonzero(auto)
            bad = ids[~(np.isfinite(core.q[ids]).all(1) & np.isfinite(core.v[ids]).all(1))]
            core.q[bad] = 0.0
            core.v[bad] = 0.0
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        # same-step: the core resets the envs that end in this step (info["reset_ids"], final_obs;
        # the final states are not part of the Gymnasium infos, so they are not computed)
        obs, rew, term, trunc, info = core.step(a.reshape(B, self.n_fingers, ACTION_DIM))
        if same_step:
            obs, final = core.reset_done(obs, final_state=False)
            info.update(final)
        obs = obs.reshape(B, -1)
        infos: dict[str, Any] = {k: info[k] for k in INFO_KEYS}
        present = np.ones(B, dtype=bool)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and auto.any():
            ids = np.flatnonzero(auto)
            obs[ids] = core.reset(env_ids=ids).reshape(B, -1)[ids]
            rew[ids] = 0.0
            term[ids] = False
            trunc[ids] = False
            present[ids] = False
            for v in infos.values():
                v[ids] = 0.0
        done = term | trunc
        if same_step and done.any():
            ids = info["reset_ids"]
            final_obs = np.full(B, None, dtype=object)
            for j, i in enumerate(ids):
                final_obs[i] = info["final_obs"][j].reshape(-1)
            final_info = {k: np.zeros_like(v) for k, v in infos.items()}
            for k, v in infos.items():
                final_info[k][ids] = v[ids]
                final_info["_" + k] = done.copy()
                v[ids] = 0.0
            present[ids] = False
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = final_info, done.copy()
        if present.any():
            for k in INFO_KEYS:
                infos["_" + k] = present.copy()
        else:  # as SyncVectorEnv: no env reported step metrics
            for k in INFO_KEYS:
                del infos[k]
        self._autoreset = done
        if self.render_mode == "human":
            self.render()
        return obs, rew, term, trunc, infos

    # ------------------------------------------------------------------ render
    def render(self) -> tuple[np.ndarray, ...] | None:
        """``rgb_array``: a tuple of B frames (as ``SyncVectorEnv``); ``human``: env 0 in a
        window."""
        if self.render_mode is None:
            return None
        from .render import Renderer

        ids = [0] if self.render_mode == "human" else range(self.num_envs)
        frames = []
        for i in ids:
            if i not in self._renderers:
                self._renderers[i] = Renderer(self.core, i, self.render_mode)
            frames.append(self._renderers[i].render())
        return None if self.render_mode == "human" else tuple(frames)

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without the renderers (made again by ``render``)."""
        state = self.__dict__.copy()
        state["_renderers"] = {}
        return state

    def close_extras(self, **kwargs: Any) -> None:
        for r in getattr(self, "_renderers", {}).values():  # also after a failed __init__
            r.close()
        self._renderers = {}
