"""Gymnasium single-agent (centralized) view of the cooperative-pushing task: ``CoopPush-v0``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from .config import EnvConfig, keyword_table, make_config
from .core import CoopPushCore
from .layout import ACTION_DIM, memory_table, observation_table
from .views import SingleCoreView, action_box, as_real_array, observation_box

__all__ = ["CoopPushCentralizedEnv"]


class CoopPushCentralizedEnv(SingleCoreView, gym.Env):
    """
    ## Description

    N robot fingers (default 3, the paper's contacts, eq. 39) push a planar rigid triangle on a
    table with unknown, randomised support friction so that it tracks a reference trajectory
    ``q_d(t)`` (dynamic, not quasi-static, pushing). One centralized agent chooses all finger
    forces; this is the single-agent view of :class:`coop_env.parallel.CoopPushParallelEnv`
    (both wrap :class:`coop_env.core.CoopPushCore` with one environment).

    ## Action Space

    ``Box(-1, 1, (2N,), float32)``: for finger ``i`` the pair ``(a[2i], a[2i+1])``, mapped by
    :func:`coop_env.layout.action_to_force`.

    | Index | Action | Maps to | Unit |
    |-------|--------|---------|------|
    | 2i | normal command ``a0`` in [-1, 1] | ``F_n = F_max (a0 + 1) / 2`` in [0, F_max] | N |
    | 2i+1 | tangential command ``a1`` in [-1, 1] | ``F_t = a1 mu_f F_n`` (inside the cone) | N |

    Out-of-range values are clipped. With ``action_mode="force"`` the actions are the forces
    ``(F_n, F_t)`` in newtons (``F_n`` in [0, F_max], ``F_t`` clipped to ``|F_t| <= mu_f F_n``).

    ## Observation Space

    ``Box(-inf, inf, (N obs_dim(N),), float32)``: the N per-finger observations concatenated
    (finger 0 first), each laid out as :func:`coop_env.layout.obs_layout` (object frame, scaled
    to order 1):

{obs_table}

    The ``memory`` keyword appends optional memory channels to each finger's observation (off by
    default; ``coop_env.layout.MEMORY_CHANNELS``, slices ``obs_layout(N, memory)``):

{memory_table}

    ## Rewards

    ``w_pos exp(-|e_p| / 0.05) + w_theta exp(-|e_theta| / 0.2) - w_force max_i F_in / F_scale
    - w_termination [terminated]`` (mirrors eq. 2; ``F_scale = f_max`` or 30 N if unbounded).
    Default weights ``pos=1, theta=0.5, force=0.2, termination=20`` (``reward_weights``).

    ## Starting State

    The object starts at rest near the reference's initial pose (up to 2 cm and 0.05 rad off;
    the paper task starts at ``(1, 0.5, 0.2)``). The support friction (pressure distribution,
    ``mu``, and for ``preset="hard"`` mass and finger friction) is drawn from the env's seeded
    generator per episode (``preset``).

    ## Episode End

    1. Termination: position error above ``termination["pos"]`` (default 0.5 m) or orientation
       error above ``termination["theta"]`` (default 1.5 rad), or a non-finite state. Never with
       ``termination=None`` (the default for ``task="paper"``).
    2. Truncation: ``max_cycles`` control steps (default 500, i.e. 5 s at 100 Hz).

    ## Info

    After a step (:data:`coop_env.layout.INFO_KEYS`, the PettingZoo infos carry the same):
    ``pos_err`` (m), ``theta_err`` (rad), ``max_normal`` (N), ``normal_forces`` (N,),
    ``tangential_forces`` (N,), ``friction_power`` (W, <= 0), ``time`` (s). Reset: empty.

    ## Arguments

    The configuration keywords of :func:`coop_env.make_config` (``coop_env.config.FIELDS``):

{keyword_table}

    ```python
    import gymnasium as gym, coop_env
    env = gym.make("CoopPush-v0", task="figure8", preset="hard")
    ```

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}
    _render_hint = "gymnasium.make"

    def __init__(self, config: EnvConfig | None = None, **kwargs: Any):
        self.core = CoopPushCore(num_envs=1, config=config if config is not None
                                 else make_config(**kwargs))
        cfg = self.cfg = self.core.cfg
        n = self.n_fingers = cfg.n_fingers
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / cfg.control_dt}
        self.render_mode = cfg.render_mode
        self.observation_space = observation_box(n * self.core.obs_dim)
        self.action_space = action_box(cfg, n)
        self._shape = (ACTION_DIM * n,)
        self._needs_reset = True
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New episode; ``seed`` reseeds the env's generator (``None`` continues its stream).

        ``options``: exact friction parameters of the episode (``coop_env.core.FRICTION_OPTIONS``,
        e.g. ``{"mu": 0.4, "mass_scale": 1.1}``), read back by ``core.friction_params()``; unknown
        keys or bad values raise ``ValueError``."""
        super().reset(seed=seed)
        obs = self.core.reset(seed=seed, options=options)
        self._needs_reset = False
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode == "human":
            self.render()
        return obs.reshape(-1), {}

    def step(self, action: Any):
        if self._needs_reset:
            raise ValueError("step() called before reset() or after the episode ended; "
                             "call reset() first")
        a = as_real_array(action, self._shape, "action")
        core = self.core
        obs, r, terminated, truncated, info = core.step_single(a.reshape(1, self.n_fingers, ACTION_DIM))
        self._needs_reset = terminated or truncated
        if self.render_mode == "human":
            self.render()
        return obs.reshape(-1), r, terminated, truncated, info




def _indent(table: str) -> str:
    return "\n".join("    " + row for row in table.splitlines())


if CoopPushCentralizedEnv.__doc__:  # the tables come from their one home (no docstrings under -OO)
    CoopPushCentralizedEnv.__doc__ = CoopPushCentralizedEnv.__doc__.replace(
        "{obs_table}", _indent(observation_table())).replace("{keyword_table}", _indent(keyword_table())).replace(
        "{memory_table}", _indent(memory_table()))
