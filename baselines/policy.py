"""The paper's planner and its ablations as policies on the coop-push environments.

A policy maps what the environment returns (observations and the global ``state()``) to finger
actions in the env's action space; it never reads the hidden friction (except ``oracle``, which
is an upper bound by construction). The two levels of the planner (Section III):

1. the NN-H-infinity generalized controller ``u_bar`` (eq. 27-29, :mod:`baselines.hinf`), world
   frame, with the nominal mass and inertia of ``config.body``;
2. the coordination ``G(theta) F = u_bar`` (eq. 36-37, :mod:`baselines.coordination`) with
   ``G = coop_env.grasp_matrix(W, theta)``.

| name | wrench controller | coordination | reads hidden friction |
| --- | --- | --- | --- |
| ``baseline`` | NN-H-inf (eq. 27-29, adaptive ``f_hat``) | minimax LP (eq. 37) | no |
| ``pd-lp`` | ``u0`` only, no network | minimax LP | no |
| ``oracle`` | exact linearisation, true friction, mass, inertia | minimax (reachable true mu_f) | yes, core= |
| ``qp`` | NN-H-inf | minimum sum of squared forces | no |

Each is one :class:`PolicySpec` entry of :data:`POLICY_REGISTRY` (name, description, the class or
function that builds it, what it reads); adding an analytic policy is one :func:`register_policy`
call (CONTRIBUTING.md, "Adding a policy").

Sampling (docs/design.md, erratum 8): the policy acts every ``config.control_dt`` with the forces held.
A ``rho`` that this period cannot keep stable is refused (``ValueError`` naming rho and the
period); the default ``rho`` is the smallest the period holds with a two-sided gain margin of
``DEFAULT_GAIN_MARGIN`` (2, i.e. 6 dB), rounded up to three significant digits (0.345 at 10 ms).
The margin must hold with the adaptation running and frozen, so the ablations share the
baseline's default rho.

No wind-up: whenever the coordination flags a wrench as unreachable (finite ``f_max``), the
adaptation of that environment is frozen for the step (``anti_windup=True``, the default).

The oracle evaluates the true friction at the mean twist of the coming control period (the current
twist plus half a period of the commanded acceleration), not at the current twist, where an object at
rest would get no friction feedforward (:meth:`PlannerPolicy._mid_twist`).
The oracle's LP uses the finger cone the action space can apply (:func:`coop_env.layout.reachable_mu`):
the true ``mu_f``, capped at the nominal one in the normalised action mode, whose ``a1`` scales the
nominal cone.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from coop_env import EnvConfig, grasp_matrix, make_config
from coop_env.config import ACTION_MODES
from coop_env.layout import agent_names, forces_to_actions, reachable_mu, state_layout
from coop_env.registry import Names, Registry

from .hinf import (
    DEFAULT_ETA,
    DEFAULT_GAIN_MARGIN,
    PAPER_K1,
    PAPER_K2,
    PAPER_Q,
    NeuralApproximator,
    NNHinfController,
    hinf_design,
)
from .sampled import check_sampling, gain_margin, min_stable_rho

__all__ = [
    "POLICY_NAMES",
    "POLICY_REGISTRY",
    "PolicySpec",
    "register_policy",
    "PlannerSettings",
    "policy_requirements",
    "available_policies",
    "default_rho",
    "PlannerPolicy",
    "BaselinePolicy",
    "PDLPPolicy",
    "OraclePolicy",
    "QPPolicy",
    "make_policy",
]


@dataclass(frozen=True)
class PolicySpec:
    """One analytic policy of :data:`POLICY_REGISTRY`: its name, a one-line description, how to build
    it and what it needs from the evaluation code.

    ``make(config, num_envs, core, **settings)`` returns the policy: ``reset(env_ids)`` at episode
    starts and ``act_batch(obs, state) -> actions (B, N, 2)`` in the env's action space (``core`` is
    the ``CoopPushCore`` it acts on; keywords change single settings, for a planner
    :class:`PlannerSettings`). A :class:`PlannerPolicy` subclass is such a ``make``."""

    name: str
    description: str
    make: Callable[..., Any]
    needs_core: bool = False  # must be given ``core=`` (reads the simulator's hidden parameters)
    reads_hidden_friction: bool = False
    inputs: tuple[str, ...] = ("state",)  # what ``act_batch`` reads: "state" (global state) and/or "obs"
    action_modes: tuple[str, ...] = ACTION_MODES  # the env action modes it supports
    adaptive: bool = False  # keeps per-episode internal state: call ``reset(env_ids)`` at episode start
    coordination: str | None = "minimax"  # how the wrench is split among the fingers (None: no wrench)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"PolicySpec name must be a non-empty str, got {self.name!r}")
        if not callable(self.make):
            raise TypeError(f"PolicySpec make must be a callable make(config, num_envs, core, **settings), "
                            f"got {self.make!r}")
        bad = set(self.inputs) - {"state", "obs"}
        if not self.inputs or bad:
            raise ValueError(f"PolicySpec inputs must be among ('state', 'obs'), got {self.inputs!r}")
        if not self.action_modes or set(self.action_modes) - set(ACTION_MODES):
            raise ValueError(f"PolicySpec action_modes must be among {ACTION_MODES}, got {self.action_modes!r}")


#: name -> :class:`PolicySpec` (reading it loads the installed plugins first: ``coop_env.plugins``)
POLICY_REGISTRY: Registry[PolicySpec] = Registry("policy", PolicySpec)
#: the analytic policy names (live view of :data:`POLICY_REGISTRY`)
POLICY_NAMES = Names(POLICY_REGISTRY)


def register_policy(spec: PolicySpec, replace: bool = False) -> PolicySpec:
    """Add an analytic policy: :func:`make_policy`, ``coop-push evaluate --policy NAME``, ``compare
    --analytic`` and the reports then accept it (in this process; in every process when called by an
    installed plugin, ``coop_env.plugins``)."""
    return POLICY_REGISTRY.register(spec, replace)


def available_policies() -> tuple[str, ...]:
    """The analytic policy names accepted by :func:`make_policy`."""
    return tuple(POLICY_NAMES)


def policy_requirements(name: str) -> PolicySpec:
    """What policy ``name`` needs (``needs_core``, inputs, whether it reads hidden friction)."""
    return POLICY_REGISTRY[POLICY_REGISTRY.check(name, "policy name")]


_RHO_CACHE: dict[tuple, float] = {}


def default_rho(control_dt: float, eta: float = DEFAULT_ETA,
                margin: float = DEFAULT_GAIN_MARGIN, K1: Any = PAPER_K1, K2: Any = PAPER_K2,
                Q: Any = PAPER_Q, xi_norm2: float = 17.0) -> float:
    """The smallest rho (``R = rho^2 I``) whose sampled loop at ``control_dt`` keeps the gain
    margin ``margin`` with the adaptation running and frozen
    (:func:`baselines.sampled.min_stable_rho`), rounded up to 3 significant digits: 0.345 at
    10 ms, 0.241 at 5 ms, 0.107 at 1 ms, 0.0475 at 0.2 ms (eta = 10, margin 2)."""
    key = (float(control_dt), float(eta), float(margin), float(xi_norm2),
           np.asarray(K1, float).tobytes(), np.asarray(K2, float).tobytes(),
           np.asarray(Q, float).tobytes())
    if key not in _RHO_CACHE:
        r = min_stable_rho(control_dt, margin, eta, K1, K2, Q, xi_norm2)
        scale = 10.0 ** (math.floor(math.log10(r)) - 2)
        _RHO_CACHE[key] = float(f"{math.ceil(r / scale * (1 - 1e-12)) * scale:.3g}")
    return _RHO_CACHE[key]


def _coordination():
    from . import coordination  # imported lazily: written alongside this module
    return coordination


@dataclass(frozen=True, eq=False)
class PlannerSettings:
    """The planner's design choices (Section III), the defaults the paper's and docs/design.md's.

    ``rho`` (default: the smallest the control period holds with ``margin``, :func:`default_rho`),
    ``eta`` (adaptation gain, :data:`baselines.hinf.DEFAULT_ETA`), ``K1``, ``K2``, ``Q``, ``R``
    (eq. 21, 30; default the paper's and ``rho^2 I``), ``margin`` (gain margin for the default rho),
    ``use_nn`` (the neural approximator, eq. 9-13), ``coordination`` (``"minimax"``, eq. 37, or
    ``"qp"``), ``oracle`` (the true friction, mass and inertia; needs the core), ``anti_windup``
    (freeze the adaptation where the wrench is unreachable), ``approximator``
    (:class:`baselines.hinf.NeuralApproximator`), ``leakage``, ``theta_bound``, ``adaptation_sign``
    (see :class:`baselines.hinf.NNHinfController`).
    """

    rho: float | None = None
    eta: float = DEFAULT_ETA
    K1: Any = field(default_factory=lambda: PAPER_K1)  # the paper's arrays themselves, not copies
    K2: Any = field(default_factory=lambda: PAPER_K2)
    Q: Any = field(default_factory=lambda: PAPER_Q)
    R: Any = None
    margin: float = DEFAULT_GAIN_MARGIN
    use_nn: bool = True
    coordination: str = "minimax"
    oracle: bool = False
    anti_windup: bool = True
    approximator: NeuralApproximator | None = None
    leakage: float = 0.0
    theta_bound: float | None = None
    adaptation_sign: float = 1.0


class PlannerPolicy:
    """The two-level planner of Section III as a (batched) policy.

    Arguments: ``config`` (``EnvConfig`` or a dict of env keywords), ``num_envs`` (B), ``core``
    (the ``CoopPushCore``; only the oracle reads it), ``settings`` (:class:`PlannerSettings`; the
    policy's own defaults when ``None``) and keywords that change single settings (``rho=0.3``).

    ``stats`` counts the coordination solves (decisions = env-steps), the unreachable ones and
    the wall time spent in the solver."""

    name = "baseline"
    #: the settings this policy starts from, and those it always has
    defaults: ClassVar[dict[str, Any]] = {}
    fixed: ClassVar[dict[str, Any]] = {}

    def __init__(self, config: EnvConfig | dict | None = None, num_envs: int = 1, core: Any = None,
                 settings: PlannerSettings | None = None, **overrides: Any):
        base = settings if settings is not None else PlannerSettings(**self.defaults)
        self.settings = ps = dataclasses.replace(base, **{**overrides, **self.fixed})
        coordination, oracle = ps.coordination, ps.oracle
        if config is None and core is not None:
            config = core.cfg
        if config is None:
            config = make_config()
        elif isinstance(config, dict):
            config = make_config(**config)
        elif not isinstance(config, EnvConfig):
            raise TypeError(f"config must be an EnvConfig or a dict of env keywords, got "
                            f"{type(config).__name__}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if coordination not in ("minimax", "qp"):
            raise ValueError(f"coordination must be 'minimax' or 'qp', got {coordination!r}")
        self.cfg = config
        self.num_envs = int(num_envs)
        self.n_fingers = config.n_fingers
        self.oracle = bool(oracle)
        if self.oracle:
            if core is None:
                raise ValueError("the oracle policy reads the true friction: give core= "
                                 "(the CoopPushCore it acts on)")
            if core.num_envs != self.num_envs:
                raise ValueError(f"core has {core.num_envs} envs but num_envs={self.num_envs}")
        if core is not None and core.n_fingers != self.n_fingers:
            raise ValueError(f"core has {core.n_fingers} fingers, config {self.n_fingers}")
        self.core = core
        self.use_nn = bool(ps.use_nn) and not self.oracle
        eta_eff = float(ps.eta) if self.use_nn else 0.0
        self.dt = float(config.control_dt)
        self.margin = float(ps.margin)
        net = ps.approximator if ps.approximator is not None else NeuralApproximator()
        rho = ps.rho
        if rho is None:
            rho = default_rho(self.dt, eta_eff, self.margin, ps.K1, ps.K2, ps.Q, net.n_neurons)
        self.design = hinf_design(rho, ps.K1, ps.K2, ps.Q, ps.R)
        check_sampling(self.design, self.dt, eta=eta_eff, margin=1.0, xi_norm2=net.n_neurons)
        self.rho = float(rho)
        self.eta = eta_eff
        self.coordination = coordination
        self.anti_windup = bool(ps.anti_windup)
        body = config.body
        self.controller = NNHinfController(
            self.design, body.mass, body.inertia, self.num_envs, eta=max(eta_eff, 0.0),
            approximator=net, use_nn=self.use_nn, leakage=ps.leakage,
            theta_bound=ps.theta_bound, adaptation_sign=ps.adaptation_sign)
        self.W = np.array(config.grasp.W, dtype=float)
        self.mu_f = float(config.mu_f)
        self.f_max = config.f_max
        self.action_mode = config.action_mode
        self.agents = agent_names(self.n_fingers)
        self._state = state_layout(self.n_fingers)
        self.last_wrench = np.zeros((self.num_envs, 3))
        self.last_result: Any = None
        self.last_forces = np.zeros((self.num_envs, self.n_fingers, 2))
        self.stats = {"calls": 0, "solves": 0, "unreachable": 0, "solve_time": 0.0,
                      "frozen": 0, "nonfinite": 0}
        coord = _coordination()
        self._solve = coord.qp_distribution if coordination == "qp" else coord.minimax_distribution

    # ------------------------------------------------------------------ interface
    @property
    def spec(self) -> PolicySpec:
        """What this policy needs (:func:`policy_requirements` of its name)."""
        return policy_requirements(self.name)

    def info(self) -> dict[str, Any]:
        """JSON-able description (name, rho, eta, period, margin, options)."""
        return {"name": self.name, "rho": self.rho, "eta": self.eta, "control_dt": self.dt,
                "gain_margin_required_for_default_rho": self.margin,
                "gain_margin": gain_margin(self.design, self.dt, self.eta),
                "use_nn": self.use_nn, "coordination": self.coordination,
                "oracle": self.oracle, "anti_windup": self.anti_windup,
                "n_neurons": self.controller.net.n_neurons}

    def reset(self, env_ids: Any = None) -> None:
        """Start new episodes for ``env_ids`` (default all): ``Theta(0) = 0``."""
        self.controller.reset(env_ids)

    def wrench(self, state: np.ndarray) -> np.ndarray:
        """The generalized force ``u_bar`` (B, 3), world frame (eq. 27), from ``state()``."""
        s = np.asarray(state, dtype=float)
        L = self._state
        if s.ndim != 2 or s.shape[0] != self.num_envs or s.shape[1] < L.finger_forces.start:
            raise ValueError(f"state must have shape ({self.num_envs}, {L.dim}), got {s.shape}")
        q, v, qd, dqd, ddqd = s[:, L.pose], s[:, L.vel], s[:, L.ref_pose], s[:, L.ref_vel], s[:, L.ref_acc]
        if self.oracle:
            ff, m, inertia = self._true_friction(q, self._mid_twist(q, v, qd, dqd, ddqd))
            return self.controller.wrench(q, v, qd, dqd, ddqd, feedforward=ff, mass=m,
                                          inertia=inertia)
        return self.controller.wrench(q, v, qd, dqd, ddqd)

    def act_batch(self, obs: Any, state: np.ndarray) -> np.ndarray:
        """Actions (B, N, 2) in the env's action space from ``state()`` (B, state_dim(N)).

        ``obs`` is accepted for interface compatibility and not read."""
        s = np.asarray(state, dtype=float)
        u = self.wrench(s)
        G = grasp_matrix(self.W, s[:, self._state.pose][:, 2])
        mu = reachable_mu(self.cfg, self.core.mu_f_true) if self.oracle else self.mu_f
        finite = np.all(np.isfinite(u), axis=1) & np.all(np.isfinite(G), axis=(1, 2))
        if not finite.all():  # a diverged env (its episode ends): push with zero force
            u = np.where(finite[:, None], u, 0.0)
            G = np.where(finite[:, None, None], G, self.W)
            self.stats["nonfinite"] += int((~finite).sum())
        t0 = time.perf_counter()
        res = self._solve(G, u, mu, self.f_max)
        self.stats["solve_time"] += time.perf_counter() - t0
        self.stats["calls"] += 1
        self.stats["solves"] += self.num_envs
        reachable = np.asarray(res.reachable, dtype=bool) & finite
        n_bad = int((~reachable).sum())
        self.stats["unreachable"] += n_bad
        if self.anti_windup and n_bad:
            self.stats["frozen"] += n_bad
            self.controller.adapt(self.dt, active=reachable)
        else:
            self.controller.adapt(self.dt)
        forces = np.asarray(res.forces, dtype=float)
        if not finite.all():
            forces = np.where(finite[:, None, None], forces, 0.0)
        self.last_wrench, self.last_result, self.last_forces = u, res, forces
        return self.forces_to_actions(forces)

    def act(self, observations: dict, state: np.ndarray) -> dict:
        """Single env (``num_envs == 1``): ``{agent: action}`` from the observation dict and
        ``state()`` (state_dim(N),)."""
        if self.num_envs != 1:
            raise ValueError(f"act() is for a single env; this policy has num_envs="
                             f"{self.num_envs}: use act_batch")
        s = np.asarray(state, dtype=float).reshape(1, -1)
        a = self.act_batch(observations, s)[0]
        return {agent: a[i].astype(np.float32) for i, agent in enumerate(self.agents)}

    # ------------------------------------------------------------------ helpers
    def forces_to_actions(self, forces: np.ndarray) -> np.ndarray:
        """Finger forces (B, N, 2) -> the env's actions (:func:`coop_env.layout.forces_to_actions`,
        the inverse of the env's action mapping)."""
        return forces_to_actions(forces, self.cfg)

    def _mid_twist(self, q: np.ndarray, v: np.ndarray, qd: np.ndarray, dqd: np.ndarray,
                   ddqd: np.ndarray) -> np.ndarray:
        """The twist half a control period ahead under the commanded acceleration
        ``q_d'' - K1 e1 - K2 e2 + u0`` (eq. 27 without ``f_hat``), world frame: the mean twist of
        the step the held wrench produces, where the oracle evaluates the true friction. At the
        current twist instead, an object at rest gets no friction feedforward (Coulomb friction
        at zero speed is zero in the model of eq. 1) and stays stuck until the linear part alone
        breaks stiction (on ``hold``, which starts at rest; docs/design.md, "The oracle")."""
        e = self.controller.tracking_error(q, v, qd, dqd)
        return v + 0.5 * self.dt * (ddqd - e @ self.design.total_gain.T)

    def _true_friction(self, q: np.ndarray, v: np.ndarray):
        """World-frame support friction wrench ``S F(v)`` at the current twist, true mass and
        inertia (oracle only: reads ``core.cw``, ``core.quad.points``, ``core.sF/sT``)."""
        from coop_env.core import FRICTION_EPS
        from coop_env.friction import friction_wrench
        core = self.core
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        vb = np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)
        fb = friction_wrench(vb, core.quad.points, core.cw, eps=FRICTION_EPS)
        fb[:, :2] *= core.sF[:, None]
        fb[:, 2] *= core.sT
        fw = np.stack([c * fb[:, 0] - s * fb[:, 1], s * fb[:, 0] + c * fb[:, 1], fb[:, 2]], axis=1)
        return fw, core.mass, core.inertia


class BaselinePolicy(PlannerPolicy):
    """``baseline``: NN-H-infinity wrench controller (eq. 27-29) + minimax LP (eq. 37)."""

    name = "baseline"


class PDLPPolicy(PlannerPolicy):
    """``pd-lp``: the linear part only, ``u_bar = Mt^-1 (q_d'' - K1 e1 - K2 e2 + u0)``."""

    name = "pd-lp"
    defaults = {"use_nn": False}


class OraclePolicy(PlannerPolicy):
    """``oracle``: exact feedback linearisation with the true friction, mass and inertia."""

    name = "oracle"
    fixed = {"oracle": True}


class QPPolicy(PlannerPolicy):
    """``qp``: the NN-H-infinity wrench split by minimum sum of squared forces."""

    name = "qp"
    defaults = {"coordination": "qp"}


register_policy(PolicySpec("baseline", "NN-H-infinity wrench controller + minimax LP (the paper)",
                           BaselinePolicy, adaptive=True))
register_policy(PolicySpec("pd-lp", "H-infinity u0 only (no neural network) + minimax LP", PDLPPolicy))
register_policy(PolicySpec("oracle", "exact feedback linearisation with the true friction + minimax LP "
                           "(upper bound)", OraclePolicy, needs_core=True, reads_hidden_friction=True))
register_policy(PolicySpec("qp", "NN-H-infinity wrench controller + minimum-sum-of-squares split", QPPolicy,
                           adaptive=True, coordination="qp"))


def make_policy(name: str, config: EnvConfig | dict | None = None, num_envs: int = 1,
                core: Any = None, **kw: Any) -> Any:
    """Build analytic policy ``name`` (one of :data:`POLICY_NAMES`) for ``num_envs`` envs of
    ``config``; ``oracle`` needs ``core=``. Keywords change single settings (the planners':
    :class:`PlannerSettings`)."""
    return policy_requirements(name).make(config, num_envs, core, **kw)
