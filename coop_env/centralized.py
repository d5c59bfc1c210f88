"""Gymnasium single-agent (centralized) view of the cooperative-pushing task: ``CoopPush-v0``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from .config import EnvConfig, make_config
from .core import CoopPushCore
from .parallel import SingleCoreView, action_box, as_real_array, observation_box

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

    ``Box(-1, 1, (2N,), float32)``: for finger ``i`` the pair ``(a[2i], a[2i+1])``.

    | Index | Action | Maps to | Unit |
    |-------|--------|---------|------|
    | 2i | normal command ``a0`` in [-1, 1] | ``F_n = F_max (a0 + 1) / 2`` in [0, F_max] | N |
    | 2i+1 | tangential command ``a1`` in [-1, 1] | ``F_t = a1 mu_f F_n`` (inside the cone) | N |

    Out-of-range values are clipped. With ``action_mode="force"`` the actions are the forces
    ``(F_n, F_t)`` in newtons (``F_n`` in [0, F_max], ``F_t`` clipped to ``|F_t| <= mu_f F_n``).

    ## Observation Space

    ``Box(-inf, inf, (N (18 + N),), float32)``: the N per-finger observations concatenated
    (finger 0 first). Each block of ``18 + N``:

    | Index | Observation | Frame | Scale |
    |-------|-------------|-------|-------|
    | 0-1 | position error ``q - q_d`` (x, y) | object | / 0.1 m |
    | 2 | orientation error (wrapped) | - | / 0.5 rad |
    | 3-4 | velocity error | object | / 0.5 m/s |
    | 5 | angular velocity error | - | / 1 rad/s |
    | 6-7 | reference velocity | object | / 0.5 m/s |
    | 8 | reference angular velocity | - | / 1 rad/s |
    | 9-10 | reference acceleration | object | / 1 m/s^2 |
    | 11 | reference angular acceleration | - | / 1 rad/s^2 |
    | 12-13 | ``cos theta``, ``sin theta`` | world | 1 |
    | 14-15 | the finger's contact point ``L_i`` | object | / 0.1 m |
    | 16-17 | the finger's inward normal ``n_i`` | object | 1 |
    | 18 .. 18+N-1 | one-hot finger index | - | 1 |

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

    After a step: ``pos_err`` (m), ``theta_err`` (rad), ``max_normal`` (N), ``normal_forces``
    (N,), ``tangential_forces`` (N,), ``friction_power`` (W, <= 0), ``time`` (s). Reset: empty.

    ## Arguments

    | Keyword | Default | Meaning |
    |---------|---------|---------|
    | ``task`` | ``"circle"`` | ``paper``, ``circle``, ``figure8``, ``line``, ``random``, ``hold`` |
    | ``preset`` | ``"pressure"`` | friction randomisation: ``none``, ``paper``, ``pressure``, ``hard`` |
    | ``f_max`` | 30.0 | largest normal force (N); ``None`` needs ``action_mode="force"`` |
    | ``mu_f`` | 0.8 | finger friction coefficient |
    | ``control_dt`` | 0.01 | control period (s) |
    | ``physics_dt`` | 0.002 | physics step (s), divides ``control_dt`` |
    | ``max_cycles`` | 500 | steps before truncation |
    | ``body`` | paper triangle | ``{"vertices": [[x, y], ...], "density": 200.0}`` |
    | ``contacts`` | paper contacts | ``[{"edge": i, "s": fraction}, ...]`` or points |
    | ``reward_weights`` | see Rewards | ``{pos, theta, force, termination}`` |
    | ``termination`` | ``"default"`` | ``{"pos": m, "theta": rad}`` or ``None`` |
    | ``render_mode`` | ``None`` | ``"rgb_array"`` or ``"human"`` |
    | ``action_mode`` | ``"normalized"`` | or ``"force"`` (newtons) |
    | ``quadrature`` | 8 | friction cells per fan edge (``n_edges n^2`` cells) |
    | ``require_force_closure`` | True | reject grasps that are not force-closure |
    | ``render_pressure`` | False | draw the pressure distribution as a heat map |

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
        self._shape = (2 * n,)
        self._needs_reset = True
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New episode; ``seed`` reseeds the env's generator (``None`` continues its stream).
        ``options`` is accepted and ignored."""
        super().reset(seed=seed)
        obs = self.core.reset(seed=seed)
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
        obs, rew, term, _, info = self.core.step(a.reshape(1, self.n_fingers, 2))
        terminated = bool(term[0])
        truncated = (not terminated) and int(self.core.steps[0]) >= self.cfg.max_cycles
        self._needs_reset = terminated or truncated
        out = {
            "pos_err": float(info["pos_err"][0]),
            "theta_err": float(info["theta_err"][0]),
            "max_normal": float(info["max_normal"][0]),
            "normal_forces": info["normal_forces"][0],
            "tangential_forces": info["tangential_forces"][0],
            "friction_power": float(info["friction_power"][0]),
            "time": float(info["time"][0]),
        }
        if self.render_mode == "human":
            self.render()
        return obs.reshape(-1), float(rew[0]), terminated, truncated, out
