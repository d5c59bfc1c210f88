"""The batched simulator and task: B environments stepped at once (arrays ``(B, ...)``).

``CoopPushCore`` owns the physics state, the hidden friction, the reference trajectories,
observations, rewards and termination. The PettingZoo, Gymnasium and vector environments are thin
views of it (the single env is B = 1).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import trajectories as traj
from .config import EnvConfig, make_config
from .friction import PressureField, polygon_quadrature
from .presets import PRESETS
from .rng import philox_keys
from .task_kernels import (
    PARALLEL_MIN_BATCH,
    post_parallel,
    post_serial,
    post_subset,
    reset_parallel,
    reset_serial,
    step_parallel,
    step_serial,
)

POS_SCALE = 0.1  # m
THETA_SCALE = 0.5  # rad
VEL_SCALE = 0.5  # m/s
OMEGA_SCALE = 1.0  # rad/s
ACC_SCALE = 1.0
FRICTION_EPS = 1e-5  # m/s, regularisation of v/|v| (creep speed below the limit ~ 0.6 eps)
CELL_SMOOTHING = 0.3  # l = alpha sqrt(cell area)
NEWTON_MAX_ITER = 40
NEWTON_TOL = 1e-14  # Newton decrement^2 (kg m^2/s^2); looser biases the velocity (1e-10: mm drift in 2 s)
STATE_BASE = 16

__all__ = ["CoopPushCore", "wrap_angle", "STATE_BASE"]


class _Fields:
    """Read-only sequence of the envs' pressure fields (for rendering and tests)."""

    def __init__(self, core: CoopPushCore):
        self._core = core

    def __len__(self) -> int:
        return self._core.num_envs

    def __getitem__(self, i: int) -> PressureField:
        c = self._core
        return PressureField(c._coef[i].copy(), c._lam[i].copy(), c.body.radius)


def _check_seed(seed: Any) -> None:
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                             or seed < 0):
        raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")


def wrap_angle(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


class CoopPushCore:
    """Batched cooperative-pushing simulator and task.

    Arguments: ``num_envs`` (B) and the configuration keywords of :mod:`coop_env.config`
    (``task``, ``preset``, ``f_max``, ``mu_f``, ``control_dt``, ``physics_dt``, ``max_cycles``,
    ``body``, ``contacts``, ``reward_weights``, ``termination``, ``action_mode``, ...).

    Per-environment streams: env ``i`` reset with seed ``s`` draws from
    ``numpy.random.Philox(SeedSequence(s).spawn(B)[i])`` (``rng.py``; ``N_BLOCKS`` blocks of 4
    uniforms per episode), so env 0 of a batch matches a single env with the same seed.
    """

    def __init__(self, num_envs: int = 1, config: EnvConfig | None = None, **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if config is not None and kwargs:
            raise ValueError("give either config or keywords, not both")
        self.cfg = config if config is not None else make_config(**kwargs)
        cfg = self.cfg
        B, N = int(num_envs), cfg.n_fingers
        self.num_envs, self.n_fingers = B, N
        self.body, self.grasp = cfg.body, cfg.grasp
        self.quad = polygon_quadrature(cfg.body, cfg.quadrature)
        self._rx = np.ascontiguousarray(self.quad.points[:, 0])
        self._ry = np.ascontiguousarray(self.quad.points[:, 1])
        self._rx32, self._ry32 = self._rx.astype(np.float32), self._ry.astype(np.float32)
        self._r = np.hypot(self._rx, self._ry)
        self._radius = float(self._r.max())
        self._inv_r = np.divide(1.0, self._r, out=np.zeros_like(self._r), where=self._r > 0.0)
        self._vx = np.ascontiguousarray(cfg.body.vertices[:, 0], dtype=float)
        self._vy = np.ascontiguousarray(cfg.body.vertices[:, 1], dtype=float)
        self._task, self._preset = traj.TASKS.index(cfg.task), PRESETS.index(cfg.preset)
        #: cell-extent smoothing length l of v/|v| (physics.py), metres
        self.smoothing_length = float(CELL_SMOOTHING * np.sqrt(self.quad.areas.mean()))
        self._l2 = self.smoothing_length**2
        self.W = cfg.grasp.W.copy()  # (3, 2N)
        self.obs_dim = 18 + N
        self.state_dim = STATE_BASE + 2 * N
        # state
        self.q = np.zeros((B, 3))
        self.v = np.zeros((B, 3))
        self.t = np.zeros(B)
        self.steps = np.zeros(B, dtype=np.int64)
        self.params = np.zeros((B, 3, traj.N_PARAMS))
        self.forces = np.zeros((B, N, 2))
        self.done = np.ones(B, dtype=bool)
        # hidden friction
        K = self.quad.n_cells
        self.mass = np.full(B, cfg.body.mass)
        self.inertia = np.full(B, cfg.body.inertia)
        self.cw = np.zeros((B, K))
        self._cw32 = np.zeros((B, K), dtype=np.float32)
        self.mu = np.zeros(B)
        self.sF = np.ones(B)
        self.sT = np.ones(B)
        self.mu_f_true = np.full(B, cfg.mu_f)
        self._coef = np.zeros((B, 5))
        self._lam = np.zeros((B, 2))
        #: the pressure field of each env (``fields[i]``), built on demand from its parameters
        self.fields = _Fields(self)
        self._stick = np.zeros((B, 6))
        self._newton_cache = np.zeros((B, 14))
        self._last_obs: np.ndarray | None = None  # observations of the last step or reset
        self._has_reset = False
        # diagnostics of the last step
        self.friction = np.zeros((B, 3))
        self.friction_power = np.zeros(B)
        self.newton_iters = np.zeros(B, dtype=np.int64)
        # per-env Philox streams (rng.py): key and block counter
        self._rng_keys = philox_keys(np.random.SeedSequence().spawn(B))
        self._rng_ctr = np.zeros(B, dtype=np.uint64)
        self._scale_pos = np.array([POS_SCALE, POS_SCALE])
        self._onehot = np.eye(N)
        self._Lobs = np.concatenate([cfg.grasp.points / POS_SCALE, cfg.grasp.normals], axis=1)
        self._action_shape = (B, N, 2)
        self._f_max = np.inf if cfg.f_max is None else float(cfg.f_max)
        self._use_term = cfg.termination is not None
        self._term = (np.inf, np.inf) if cfg.termination is None else (
            float(cfg.termination["pos"]), float(cfg.termination["theta"]))
        rw = cfg.reward_weights
        self._weights = np.array([rw["pos"], rw["theta"], rw["force"], rw["termination"]])
        self._obs_scales = np.array([POS_SCALE, THETA_SCALE, VEL_SCALE, OMEGA_SCALE, ACC_SCALE])
        self._qd, self._dqd, self._ddqd = np.zeros((B, 3)), np.zeros((B, 3)), np.zeros((B, 3))

    # ------------------------------------------------------------------ seeding and reset
    def seed(self, seed: int | None) -> None:
        """Reseed every environment's generator from ``seed``."""
        _check_seed(seed)
        ss = np.random.SeedSequence(None if seed is None else int(seed))
        self._rng_keys = philox_keys(ss.spawn(self.num_envs))
        self._rng_ctr[:] = 0

    def seed_envs(self, seeds: Any, env_ids: Any = None) -> None:
        """Reseed env ``env_ids[j]`` (default all) as a single env reset with ``seeds[j]``:
        ``SeedSequence(seeds[j]).spawn(1)[0]`` (Gymnasium vector envs use ``seed + i``)."""
        ids = list(range(self.num_envs)) if env_ids is None else [int(i) for i in env_ids]
        seeds = list(seeds)
        if len(seeds) != len(ids):
            raise ValueError(f"seeds must have one entry per env ({len(ids)}), got {len(seeds)}")
        for s in seeds:
            _check_seed(s)
        for i, s in zip(ids, seeds):
            self._rng_keys[i] = philox_keys(np.random.SeedSequence(None if s is None else int(s)).spawn(1))[0]
            self._rng_ctr[i] = 0

    def reset(self, seed: int | None = None, env_ids: Any = None) -> np.ndarray:
        """Reset ``env_ids`` (default all; indices or a boolean mask); ``seed`` reseeds all
        generators first. Returns the observations (B, N, obs_dim) of all environments (after a
        partial reset, the rows of the other envs are those their last step returned)."""
        if seed is not None:
            self.seed(seed)
        if env_ids is None:
            ids = np.arange(self.num_envs)
        else:
            ids = np.atleast_1d(np.asarray(env_ids))
            if ids.dtype == np.bool_:
                ids = np.flatnonzero(ids)
            if ids.dtype.kind not in "iu" or (ids.size and (ids.min() < 0 or ids.max() >= self.num_envs)):
                raise ValueError(f"env_ids must be indices in [0, {self.num_envs}), got {env_ids!r}")
        n = len(ids)
        if n == 0:
            return self.observations()
        self._has_reset = True
        cfg = self.cfg
        ids = ids.astype(np.int64)
        bad = np.zeros(self.num_envs, dtype=np.bool_)
        (reset_parallel if n >= PARALLEL_MIN_BATCH else reset_serial)(
            ids, self._rng_keys, self._rng_ctr, self._task, self._preset, float(cfg.body.radius),
            self._rx, self._ry, self._r, self._inv_r, self.quad.areas, self._vx, self._vy,
            float(cfg.body.mass), float(cfg.body.inertia), float(cfg.mu_f), self.q, self.v, self.t,
            self.steps, self.params, self.forces, self.done, self.mass, self.inertia, self.mu, self.cw,
            self._cw32, self.sF, self.sT, self.mu_f_true, self._coef, self._lam, self._newton_cache,
            self._stick, bad)
        if bad.any():
            raise RuntimeError(f"pressure draw of envs {np.flatnonzero(bad).tolist()} is not non-negative")
        if self._last_obs is not None and n < self.num_envs // 4:
            # partial reset: the other rows are those the last step returned
            obs = self._last_obs.copy()
            d1, b1 = np.empty(self.num_envs), np.empty(self.num_envs, dtype=np.bool_)
            post_subset(ids, self.q, self.v, self.forces, self.params, self.t,
                        self.steps, cfg.max_cycles, self._use_term, self._term[0], self._term[1],
                        self._weights, cfg.force_scale, self._obs_scales, self._Lobs, obs, d1, b1,
                        b1, d1, d1, d1, self._qd, self._dqd, self._ddqd)
        else:
            obs = self.observations()
        self._last_obs = obs
        return obs

    # ------------------------------------------------------------------ stepping
    def action_to_forces(self, actions: np.ndarray) -> np.ndarray:
        """Normalised actions (B, N, 2) -> finger forces (F_n, F_t) in newtons.

        ``a0`` in [-1, 1] maps to ``F_n = F_max (a0 + 1) / 2``; ``a1`` to
        ``F_t = a1 mu_f F_n`` (nominal ``mu_f``). Out-of-range values are clipped. With
        ``action_mode='force'`` the actions are forces: ``F_n`` clipped to [0, F_max]."""
        a = np.asarray(actions, dtype=float)
        if self.cfg.action_mode == "normalized":
            a = np.clip(a, -1.0, 1.0)
            fn = self.cfg.f_max * 0.5 * (a[..., 0] + 1.0)
            ft = a[..., 1] * self.cfg.mu_f * fn
        else:
            hi = np.inf if self.cfg.f_max is None else self.cfg.f_max
            fn = np.clip(a[..., 0], 0.0, hi)
            ft = a[..., 1]
        return np.stack([fn, ft], axis=-1)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance every environment one control period under ``actions`` (B, N, 2).

        Environments already done are stepped too (callers reset them); see ``done``.
        Returns ``obs (B, N, obs_dim), reward (B,), terminated (B,), truncated (B,), info``.
        """
        a = self._check_actions(actions)
        return self._advance(a, self.cfg.action_mode == "normalized")

    def step_forces(self, forces: np.ndarray):
        """Like :meth:`step` with finger forces ``(F_n, F_t)`` (B, N, 2) in newtons; ``F_n`` is
        clipped to [0, F_max] and ``F_t`` to the true friction cone ``|F_t| <= mu_f F_n`` (the
        finger slips beyond it)."""
        return self._advance(self._check_actions(forces), False)

    def _check_actions(self, actions: np.ndarray) -> np.ndarray:
        a = np.asarray(actions)
        if a.shape != self._action_shape:
            raise ValueError(f"actions must have shape {self._action_shape}, got {a.shape}")
        if a.dtype.kind not in "fiub":
            raise TypeError(f"actions must be real numbers, got dtype {a.dtype}")
        a = np.ascontiguousarray(a, dtype=np.float64)
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (got NaN or inf)")
        return a

    def _advance(self, a: np.ndarray, normalized: bool):
        if not self._has_reset:
            raise ValueError("CoopPushCore.step() called before reset(); call reset() first")
        cfg, B = self.cfg, self.num_envs
        par = B >= PARALLEL_MIN_BATCH
        forces = np.empty((B, self.n_fingers, 2))
        fb = np.empty((B, 3))
        obs = np.empty((B, self.n_fingers, self.obs_dim), dtype=np.float32)
        reward, ep, eth, maxfn = np.empty(B), np.empty(B), np.empty(B), np.empty(B)
        terminated, truncated = np.empty(B, dtype=np.bool_), np.empty(B, dtype=np.bool_)
        (step_parallel if par else step_serial)(
            a, normalized, self._f_max, cfg.mu_f, self.mu_f_true, self.W, forces, fb, self.q, self.v,
            self.mass, self.inertia, self._rx32, self._ry32, self._radius, self._cw32, self.sF, self.sT,
            self._stick, self._newton_cache, cfg.physics_dt, cfg.n_substeps, self._l2, FRICTION_EPS**2,
            NEWTON_MAX_ITER, NEWTON_TOL, self.friction, self.friction_power, self.newton_iters,
            cfg.control_dt, self.params, self.t, self.steps, cfg.max_cycles, self._use_term,
            self._term[0], self._term[1], self._weights, cfg.force_scale, self._obs_scales, self._Lobs,
            obs, reward, terminated, truncated, ep, eth, maxfn, self._qd, self._dqd, self._ddqd)
        self.forces = forces
        self.done = terminated | truncated
        self._last_obs = obs
        info = {
            "pos_err": ep,
            "theta_err": eth,
            "max_normal": maxfn,
            "normal_forces": forces[..., 0].copy(),
            "tangential_forces": forces[..., 1].copy(),
            "friction_power": self.friction_power.copy(),
            "time": self.t.copy(),
        }
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ task
    def reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference's pose, velocity and acceleration (B, 3) each at the current time."""
        return traj.evaluate(self.params, self.t)

    def errors(self) -> tuple[np.ndarray, np.ndarray]:
        """Position error norm (B,) in metres and wrapped orientation error (B,) in radians."""
        qd, _, _ = self.reference()
        ep = np.hypot(self.q[:, 0] - qd[:, 0], self.q[:, 1] - qd[:, 1])
        return ep, wrap_angle(self.q[:, 2] - qd[:, 2])

    def _post_step(self):
        """numpy reference of the compiled post-step (tests compare the two)."""
        cfg = self.cfg
        qd, dqd, ddqd = self.reference()
        ep_vec = self.q[:, :2] - qd[:, :2]
        ep = np.hypot(ep_vec[:, 0], ep_vec[:, 1])
        eth = wrap_angle(self.q[:, 2] - qd[:, 2])
        fn = self.forces[..., 0]
        max_fn = fn.max(axis=1)
        w = cfg.reward_weights
        terminated = np.zeros(self.num_envs, dtype=bool)
        if cfg.termination is not None:
            terminated = (ep > cfg.termination["pos"]) | (np.abs(eth) > cfg.termination["theta"])
        terminated |= ~np.all(np.isfinite(self.q), axis=1) | ~np.all(np.isfinite(self.v), axis=1)
        reward = (w["pos"] * np.exp(-ep / 0.05) + w["theta"] * np.exp(-np.abs(eth) / 0.2)
                  - w["force"] * max_fn / cfg.force_scale - w["termination"] * terminated)
        truncated = (self.steps >= cfg.max_cycles) & ~terminated
        self.done = terminated | truncated
        info = {
            "pos_err": ep,
            "theta_err": eth,
            "max_normal": max_fn,
            "normal_forces": fn.copy(),
            "tangential_forces": self.forces[..., 1].copy(),
            "friction_power": self.friction_power.copy(),
            "time": self.t.copy(),
        }
        return self._observations(qd, dqd, ddqd), reward, terminated, truncated, info

    def observations(self) -> np.ndarray:
        """Per-agent observations (B, N, obs_dim) of the current state (compiled path)."""
        cfg, B = self.cfg, self.num_envs
        obs = np.empty((B, self.n_fingers, self.obs_dim), dtype=np.float32)
        d = np.empty(B)
        bd = np.empty(B, dtype=np.bool_)
        (post_parallel if B >= PARALLEL_MIN_BATCH else post_serial)(
            self.q, self.v, self.forces, self.params, self.t, self.steps, cfg.max_cycles,
            self._use_term, self._term[0], self._term[1], self._weights, cfg.force_scale,
            self._obs_scales, self._Lobs, obs, d, bd, bd, d, d, d, self._qd, self._dqd, self._ddqd)
        return obs

    def _observations(self, qd, dqd, ddqd) -> np.ndarray:
        """Per-agent observations (B, N, 18 + N), object frame, scaled to order 1:
        ``[e_p (2)/0.1, e_theta/0.5, e_v (2)/0.5, e_w/1, v_d (2)/0.5, w_d, a_d (2), alpha_d,
        cos theta, sin theta, L_i (2)/0.1, n_i (2), one-hot agent index (N)]``."""
        B, N = self.num_envs, self.n_fingers
        th = self.q[:, 2]
        c, s = np.cos(th), np.sin(th)

        def to_body(x, y):
            return c * x + s * y, -s * x + c * y

        ex, ey = to_body(self.q[:, 0] - qd[:, 0], self.q[:, 1] - qd[:, 1])
        evx, evy = to_body(self.v[:, 0] - dqd[:, 0], self.v[:, 1] - dqd[:, 1])
        vdx, vdy = to_body(dqd[:, 0], dqd[:, 1])
        adx, ady = to_body(ddqd[:, 0], ddqd[:, 1])
        shared = np.stack([
            ex / POS_SCALE, ey / POS_SCALE, wrap_angle(th - qd[:, 2]) / THETA_SCALE,
            evx / VEL_SCALE, evy / VEL_SCALE, (self.v[:, 2] - dqd[:, 2]) / OMEGA_SCALE,
            vdx / VEL_SCALE, vdy / VEL_SCALE, dqd[:, 2] / OMEGA_SCALE,
            adx / ACC_SCALE, ady / ACC_SCALE, ddqd[:, 2] / ACC_SCALE, c, s,
        ], axis=1)  # (B, 14)
        obs = np.empty((B, N, self.obs_dim), dtype=np.float32)
        obs[:, :, :14] = shared[:, None, :]
        obs[:, :, 14:18] = self._Lobs[None]
        obs[:, :, 18:] = self._onehot[None]
        return obs

    def state(self) -> np.ndarray:
        """Global state (B, 16 + 2N), world frame: ``X, Y, theta, Xdot, Ydot, thetadot``, the
        reference's pose, velocity and acceleration (9), time, then the last finger forces
        ``F_1n, F_1t, ..., F_Nn, F_Nt``. Holds nothing of the hidden friction."""
        qd, dqd, ddqd = self.reference()
        return np.concatenate([self.q, self.v, qd, dqd, ddqd, self.t[:, None],
                               self.forces.reshape(self.num_envs, -1)], axis=1).astype(np.float32)

    # ------------------------------------------------------------------ snapshot
    _STATE_ATTRS = ("q", "v", "t", "steps", "params", "forces", "done", "mass", "inertia", "cw",
                    "mu", "sF", "sT", "mu_f_true", "friction", "friction_power", "_stick", "_newton_cache",
                    "_cw32", "_coef", "_lam")

    def get_snapshot(self) -> dict[str, Any]:
        return {k: getattr(self, k).copy() for k in self._STATE_ATTRS}

    def set_snapshot(self, snap: dict[str, Any]) -> None:
        for k in self._STATE_ATTRS:
            setattr(self, k, snap[k].copy())
        self._last_obs = None
        self._has_reset = True
