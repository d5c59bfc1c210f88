"""The batched simulator and task: B environments stepped at once (arrays ``(B, ...)``).

``CoopPushCore`` owns the physics state, the hidden friction, the reference trajectories,
observations, rewards and termination. The PettingZoo, Gymnasium and vector environments are thin
views of it (the single env is B = 1).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from . import trajectories as traj
from .config import EnvConfig, make_config
from .friction import polygon_quadrature
from .friction_params import FRICTION_OPTIONS, FrictionParams, PressureFields
from .jit import entry_point
from .layout import (
    ACC_SCALE,
    INFO_KEYS,
    OMEGA_SCALE,
    POS_SCALE,
    STATE_BASE,
    THETA_SCALE,
    VEL_SCALE,
    WARM_START_DIM,
    actions_to_forces,
    memory_channels,
    obs_layout,
    state_layout,
)
from .presets import PRESET_REGISTRY
from .rng import philox_keys
from .task_kernels import (
    PARALLEL_MIN_BATCH,
    Friction,
    Geometry,
    Memory,
    Outputs,
    Solver,
    State,
    Streams,
    TaskSpec,
    post_memory_parallel,
    post_memory_serial,
    post_parallel,
    post_serial,
    reset_memory,
    reset_parallel,
    reset_serial,
    step_memory_parallel,
    step_memory_serial,
    step_parallel,
    step_serial,
)

FRICTION_EPS = 1e-5  # m/s, regularisation of v/|v| (creep speed below the limit ~ 0.6 eps)
CELL_SMOOTHING = 0.3  # l = alpha sqrt(cell area)
NEWTON_MAX_ITER = 40
NEWTON_TOL = 1e-14  # Newton decrement^2 (kg m^2/s^2); looser biases the velocity (1e-10: mm drift in 2 s)

__all__ = ["CoopPushCore", "wrap_angle", "STATE_BASE", "FRICTION_OPTIONS"]


def _check_seed(seed: Any) -> None:
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                             or seed < 0):
        raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")


def wrap_angle(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


class CoopPushCore(FrictionParams):
    """Batched cooperative-pushing simulator and task.

    Arguments: ``num_envs`` (B) and the configuration keywords of :mod:`coop_env.config`
    (``task``, ``preset``, ``f_max``, ``mu_f``, ``control_dt``, ``physics_dt``, ``max_cycles``,
    ``body``, ``contacts``, ``reward_weights``, ``termination``, ``action_mode``, ...).

    Per-environment streams: env ``i`` reset with seed ``s`` draws from
    ``numpy.random.Philox(SeedSequence(s).spawn(B)[i])`` (``rng.py``; ``N_BLOCKS`` blocks of 4
    uniforms per episode), so env 0 of a batch matches a single env with the same seed.

    The task and preset come from their registries (``trajectories.TASK_REGISTRY``,
    ``presets.PRESET_REGISTRY``); ``reset(options=...)`` sets exact friction parameters
    (``FRICTION_OPTIONS``, read back with :meth:`friction_params`); ``step(..., autoreset=True)``
    resets the envs that end. The arrays (``q``, ``v``, ``mu``, ``cw``, ...) are updated in place;
    the compiled kernels see them through named bundles (``task_kernels``).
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
        self._task, self._pv = traj.TASK_REGISTRY[cfg.task], PRESET_REGISTRY[cfg.preset].vector()
        #: cell-extent smoothing length l of v/|v| (physics.py), metres
        self.smoothing_length = float(CELL_SMOOTHING * np.sqrt(self.quad.areas.mean()))
        self._l2 = self.smoothing_length**2
        self.W = cfg.grasp.W.copy()  # (3, 2N)
        #: the memory channels in the observations (``layout.MEMORY_CHANNELS``; config ``memory``)
        self.memory_channels = memory_channels(cfg.memory)
        self.obs_layout, self.state_layout = obs_layout(N, cfg.memory), state_layout(N, cfg.memory)
        self.obs_dim, self.state_dim = self.obs_layout.dim, self.state_layout.dim
        # the kernels (serial, threaded) of a step and of the observations: with the memory channels or without
        mem = bool(self.memory_channels)
        self._step_kernels = (step_memory_serial, step_memory_parallel) if mem else (step_serial, step_parallel)
        self._post_kernels = (post_memory_serial, post_memory_parallel) if mem else (post_serial, post_parallel)
        # state
        self.q = np.zeros((B, 3))
        self.v = np.zeros((B, 3))
        self.t = np.zeros(B)
        self.steps = np.zeros(B, dtype=np.int64)
        self.params = np.zeros((B, 3, traj.N_PARAMS))
        self.forces = np.zeros((B, N, 2))
        self.done = np.ones(B, dtype=bool)
        #: the stored memory channels (``err_integral`` as z / tau; (B, 0) without it)
        self.memory = np.zeros((B, 3 if "err_integral" in self.memory_channels else 0))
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
        self._centre = np.zeros((B, 2))  # centre of pressure each field was fitted to
        self._mu_f_scale = np.ones(B)
        self._mass_scale = np.ones(B)
        #: the pressure field of each env (``fields[i]``), built on demand from its parameters
        self.fields = PressureFields(self)
        self._stick = np.zeros((B, 6))
        self._newton_cache = np.zeros((B, WARM_START_DIM))  # Newton's warm start (layout.WARM_START)
        self._last_obs: np.ndarray | None = None  # observations of the last step or reset
        self._has_reset = False
        # diagnostics of the last step
        self.friction = np.zeros((B, 3))
        self.friction_power = np.zeros(B)
        self.newton_iters = np.zeros(B, dtype=np.int64)
        # per-env Philox streams (rng.py): key and block counter
        self._rng_keys = philox_keys(np.random.SeedSequence().spawn(B))
        self._rng_ctr = np.zeros(B, dtype=np.uint64)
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
        # the kernels' bundles (task_kernels): views of the arrays above, updated in place
        self._geo = Geometry(self._rx, self._ry, self._rx32, self._ry32, self._r, self._inv_r, self.quad.areas,
                             self._vx, self._vy, float(cfg.body.radius), self._radius, self.W, self._Lobs,
                             float(cfg.body.mass), float(cfg.body.inertia), float(cfg.mu_f))
        self._entries: dict[Any, Any] = {}
        self._phase_timers: np.ndarray | None = None  # per-phase cycle counters (phase_timers.attach)
        self._bundle()
        self._scratch: Outputs | None = None  # result arrays of the single-env path (step_single), reused

    @property
    def cfg(self) -> EnvConfig:
        """The configuration; replacing it (e.g. ``dataclasses.replace(core.cfg, max_cycles=...)``)
        updates the episode length, periods and step sizes the kernels use."""
        return self._cfg

    @cfg.setter
    def cfg(self, cfg: EnvConfig) -> None:
        if hasattr(self, "_cfg") and memory_channels(cfg.memory) != self.memory_channels:
            raise ValueError(f"cfg: memory channels {self.memory_channels} are fixed at construction, got "
                             f"{memory_channels(cfg.memory)}")
        self._cfg = cfg
        if hasattr(self, "_state"):
            self._bundle()

    def _call(self, kernel: Any, *args: Any) -> None:
        """Run a compiled kernel on the core's bundles through its cached entry point."""
        if sys.getprofile() is not None:  # profiled: the dispatcher reports the kernel's source line
            kernel(*args)
            return
        ep = self._entries.get(kernel)
        if ep is None:
            ep = self._entries[kernel] = entry_point(kernel, args)
        ep(*args)

    def _bundle(self) -> None:
        cfg, L = self.cfg, self.obs_layout
        self._normalized = cfg.action_mode == "normalized"
        tau = (cfg.memory or {}).get("integral_tau")
        at = {name: L[name].start if name in self.memory_channels else -1 for name in ("err_integral", "last_force")}
        self._spec = TaskSpec(self._f_max, float(cfg.control_dt), int(cfg.max_cycles), self._use_term, self._term[0],
                              self._term[1], self._weights, float(cfg.force_scale), self._obs_scales)
        # the memory kernels' extra argument; none for the default kernels
        self._mem = (Memory(self.memory, 0.0 if tau is None else float(cfg.control_dt) / float(tau),
                            at["err_integral"], at["last_force"]),) if self.memory_channels else ()
        self._state = State(self.q, self.v, self.t, self.steps, self.params, self.forces, self.done)
        self._fr = Friction(self.mass, self.inertia, self.mu, self.mu_f_true, self.sF, self.sT, self._mu_f_scale,
                            self._mass_scale, self.cw, self._cw32, self._coef, self._lam, self._centre, self._stick)
        self._solver = Solver(float(cfg.physics_dt), int(cfg.n_substeps), self._l2, FRICTION_EPS**2, NEWTON_MAX_ITER,
                              NEWTON_TOL, self._newton_cache, self._phase_timers)

    def _outputs(self, n: int, obs: np.ndarray | None = None) -> Outputs:
        """Fresh result arrays for a kernel call over ``n`` envs (``obs`` to write into)."""
        N = self.n_fingers
        if obs is None:
            obs = np.empty((n, N, self.obs_dim), dtype=np.float32)
        return Outputs(np.empty((n, 3)), obs, np.empty(n), np.empty(n, dtype=np.bool_),
                       np.empty(n, dtype=np.bool_), np.empty(n), np.empty(n), np.empty(n), self._qd, self._dqd,
                       self._ddqd, self.friction, self.friction_power, self.newton_iters)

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

    def reset(self, seed: int | None = None, env_ids: Any = None, options: dict[str, Any] | None = None
              ) -> np.ndarray:
        """Reset ``env_ids`` (default all; indices or a boolean mask); ``seed`` reseeds all
        generators first. Returns the observations (B, N, obs_dim) of all environments (after a
        partial reset, the rows of the other envs are those their last step returned).

        ``options``: exact friction parameters of the envs being reset (keys ``FRICTION_OPTIONS``;
        each a scalar/one vector for all of them or one row per env), set after the usual draw,
        which is otherwise unchanged (the same streams). Bad options raise ``ValueError`` before
        anything changes. :meth:`friction_params` reads them back."""
        ids = np.arange(self.num_envs) if env_ids is None else self._env_ids(env_ids)
        n = len(ids)
        opts = self._friction_options(options, n)
        if seed is not None:
            self.seed(seed)
        if n == 0:
            return self.observations()
        self._has_reset = True
        ids = ids.astype(np.int64)
        bad = np.zeros(self.num_envs, dtype=np.bool_)
        u_traj = np.empty((n, traj.N_DRAWS))
        self._call(reset_parallel if n >= PARALLEL_MIN_BATCH else reset_serial,
            ids, Streams(self._rng_keys, self._rng_ctr), self._pv, self._geo, self._state, self._fr, self._solver,
            u_traj, bad)
        traj.sample_batch(self._task, ids, u_traj, self.params, self.q)
        if self._mem:
            self._call(reset_memory, ids, *self._mem)
        if opts:
            self._set_friction(ids, opts, bad)
        if bad.any():
            raise RuntimeError(f"pressure draw of envs {np.flatnonzero(bad).tolist()} is not non-negative")
        if self._last_obs is not None and n < self.num_envs // 4:
            # partial reset: the other rows are those the last step returned
            obs = self._last_obs.copy()
            self._call(self._post_kernels[n >= 1024], ids, self._state, self._geo, self._spec,
                       self._outputs(self.num_envs, obs), *self._mem)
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
        return actions_to_forces(actions, self.cfg)

    def step(self, actions: np.ndarray, autoreset: bool = False
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance every environment one control period under ``actions`` (B, N, 2).

        Returns ``obs (B, N, obs_dim), reward (B,), terminated (B,), truncated (B,), info``;
        ``truncated = (steps >= max_cycles) & ~terminated`` (views use it as is). Environments
        already done are stepped too unless reset; ``autoreset=True`` resets those that end in this
        step right after it (same-step autoreset, :meth:`reset_done`): their rows of ``obs`` are the
        new episodes' first observations, reward, flags and metrics stay those of the ending step,
        and ``info`` gains ``reset_ids`` and their last ``final_obs`` and ``final_state``.
        """
        a = self._check_actions(actions, autoreset)
        return self._finish(self._advance(a, self.cfg.action_mode == "normalized"), autoreset)

    def step_forces(self, forces: np.ndarray, autoreset: bool = False):
        """Like :meth:`step` with finger forces ``(F_n, F_t)`` (B, N, 2) in newtons; ``F_n`` is
        clipped to [0, F_max] and ``F_t`` to the true friction cone ``|F_t| <= mu_f F_n`` (the
        finger slips beyond it)."""
        return self._finish(self._advance(self._check_actions(forces, autoreset), False), autoreset)

    def truncate(self, env_ids: Any) -> None:
        """End the episodes of ``env_ids`` now (a time limit decided outside the core, e.g. a
        training's staggered first episodes): :meth:`reset_done` then resets them with the rest."""
        self.done[self._env_ids(env_ids)] = True

    def _env_ids(self, env_ids: Any) -> np.ndarray:
        """``env_ids`` (indices or a boolean mask) as an index array; ``ValueError`` when out of range."""
        ids = np.atleast_1d(np.asarray(env_ids))
        if ids.dtype == np.bool_:
            ids = np.flatnonzero(ids)
        if ids.dtype.kind not in "iu" or (ids.size and (ids.min() < 0 or ids.max() >= self.num_envs)):
            raise ValueError(f"env_ids must be indices in [0, {self.num_envs}), got {env_ids!r}")
        return ids

    def reset_done(self, obs: np.ndarray | None = None, final_state: bool = True
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reset the envs that are done (``done``: terminated or truncated in their last step).

        Returns the observations (B, N, obs_dim) (``obs``, default the last ones returned, with the
        reset rows replaced) and ``{"reset_ids": (n,) int64, "final_obs": (n, N, obs_dim),
        "final_state": (n, state_dim)}``: the reset envs' last observations and states
        (``final_state=False``: without ``"final_state"``, which costs a reference evaluation per
        reset env)."""
        ids = np.flatnonzero(self.done)
        last = self._last_obs if obs is None else obs
        if last is None:
            raise ValueError("reset_done() called before reset(); call reset() first")
        final = {"reset_ids": ids, "final_obs": last[ids].copy()}
        if final_state:
            final["final_state"] = self.state(ids)
        if not ids.size:
            return last, final
        fresh = last is self._last_obs
        new = self.reset(env_ids=ids)  # rows of the other envs: the last observations
        if fresh:
            return new, final
        out = last.copy()
        out[ids] = new[ids]
        return out, final

    def _finish(self, result: tuple, autoreset: bool) -> tuple:
        if not autoreset:
            return result
        obs, reward, terminated, truncated, info = result
        obs, final = self.reset_done(obs)
        info.update(final)
        return obs, reward, terminated, truncated, info

    def _check_actions(self, actions: np.ndarray, autoreset: bool = False) -> np.ndarray:
        if not isinstance(autoreset, (bool, np.bool_)):
            raise ValueError(f"autoreset must be True or False, got {autoreset!r}")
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
        B = self.num_envs
        out = self._outputs(B)
        self._call(self._step_kernels[B >= PARALLEL_MIN_BATCH],
            a, normalized, self._state, self._fr, self._geo, self._solver, self._spec, out, *self._mem)
        obs, reward, terminated, truncated = out.obs, out.reward, out.terminated, out.truncated
        ep, eth, maxfn, forces = out.ep, out.eth, out.maxfn, self.forces
        np.logical_or(terminated, truncated, out=self.done)
        self._last_obs = obs
        info = dict(zip(INFO_KEYS, (ep, eth, maxfn, forces[..., 0].copy(), forces[..., 1].copy(),
                                    self.friction_power.copy(), self.t.copy())))
        return obs, reward, terminated, truncated, info

    def step_single(self, actions: np.ndarray, checked: bool = False) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One control step of a single-environment core (``num_envs == 1``): the step of the PettingZoo
        and Gymnasium views. ``actions`` (1, N, 2) in the configured ``action_mode``.

        Returns the observations (1, N, obs_dim) (a fresh array), the reward, ``terminated`` and
        ``truncated`` as Python scalars, and the info (keys of :meth:`step`; floats, fresh (N,) arrays
        for the forces). Cheaper than :meth:`step` at B = 1: the kernel writes into result arrays reused
        from call to call and no (1,) arrays are made. ``checked=True`` skips the checks of ``actions``
        for a caller that already made them a finite float64 C-contiguous array of shape (1, N, 2)
        (the views validate them per agent, naming the agent)."""
        if self.num_envs != 1:
            raise ValueError(f"step_single() needs a core with num_envs=1, this one has {self.num_envs}; use step()")
        a = actions if checked else self._check_actions(actions)
        if not self._has_reset:
            raise ValueError("CoopPushCore.step() called before reset(); call reset() first")
        out = self._scratch
        if out is None:
            out = self._scratch = self._outputs(1)
        self._call(self._step_kernels[0], a, self._normalized, self._state, self._fr, self._geo, self._solver,
                   self._spec, out, *self._mem)
        obs = self._last_obs = out.obs.copy()
        terminated, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        self.done[0] = terminated or truncated
        f = self.forces[0]
        info = {
            "pos_err": out.ep.item(0),
            "theta_err": out.eth.item(0),
            "max_normal": out.maxfn.item(0),
            "normal_forces": f[:, 0].copy(),
            "tangential_forces": f[:, 1].copy(),
            "friction_power": self.friction_power.item(0),
            "time": self.t.item(0),
        }
        return obs, out.reward.item(0), terminated, truncated, info

    # ------------------------------------------------------------------ task
    def reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference's pose, velocity and acceleration (B, 3) each at the current time."""
        return traj.evaluate(self.params, self.t)

    def errors(self) -> tuple[np.ndarray, np.ndarray]:
        """Position error norm (B,) in metres and wrapped orientation error (B,) in radians."""
        qd, _, _ = self.reference()
        ep = np.hypot(self.q[:, 0] - qd[:, 0], self.q[:, 1] - qd[:, 1])
        return ep, wrap_angle(self.q[:, 2] - qd[:, 2])

    def observations(self) -> np.ndarray:
        """Per-agent observations (B, N, obs_dim) of the current state (compiled path)."""
        B = self.num_envs
        out = self._outputs(B)
        self._call(self._post_kernels[B >= PARALLEL_MIN_BATCH], np.arange(B), self._state, self._geo,
                   self._spec, out, *self._mem)
        return out.obs

    def state(self, env_ids: Any = None) -> np.ndarray:
        """Global state (B, state_dim), world frame: ``X, Y, theta, Xdot, Ydot, thetadot``, the
        reference's pose, velocity and acceleration (9), time, then the last finger forces
        ``F_1n, F_1t, ..., F_Nn, F_Nt``. Holds nothing of the hidden friction. ``env_ids``: just
        those rows."""
        if env_ids is None:
            q, v, t, params, forces, mem = self.q, self.v, self.t, self.params, self.forces, self.memory
        else:
            q, v, t, params, forces, mem = (x[env_ids] for x in (self.q, self.v, self.t, self.params, self.forces,
                                                                  self.memory))
        qd, dqd, ddqd = traj.evaluate(params, t)
        return np.concatenate([q, v, qd, dqd, ddqd, t[:, None], forces.reshape(len(t), 2 * self.n_fingers), mem],
                              axis=1).astype(np.float32)

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict[str, Any]:
        """The arrays and configuration; not the compiled entry points (numba closures, which do not
        pickle) nor the reused result arrays: :meth:`__setstate__` rebuilds the bundles and the entry
        points are found again on the first call (from numba's cache)."""
        state = self.__dict__.copy()
        state["_entries"] = {}
        state["_scratch"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bundle()

    # ------------------------------------------------------------------ snapshot
    _STATE_ATTRS = ("q", "v", "t", "steps", "params", "forces", "done", "memory", "mass", "inertia", "cw",
                    "mu", "sF", "sT", "mu_f_true", "friction", "friction_power", "_stick", "_newton_cache",
                    "_cw32", "_coef", "_lam", "_centre", "_mu_f_scale", "_mass_scale")

    def get_snapshot(self) -> dict[str, Any]:
        return {k: getattr(self, k).copy() for k in self._STATE_ATTRS}

    def set_snapshot(self, snap: dict[str, Any]) -> None:
        for k in self._STATE_ATTRS:
            if k in snap:  # (snapshots taken before the centre and scales were kept lack them)
                getattr(self, k)[...] = snap[k]
        self._last_obs = None
        self._has_reset = True
