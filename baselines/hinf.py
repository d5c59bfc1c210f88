"""Neural-net adaptive H-infinity wrench controller (paper Section III-A, eq. 5-35).

The lower level of the paper's planner computes the generalized force ``u_bar = (F_OX, F_OY, T_O)``
(world frame) that makes the object track ``q_d``:

- error dynamics ``e' = A e + B u0 + B (Xi Theta* - Xi Theta) + B d`` with
  ``A = [[0, I], [-K1, -K2]]``, ``B = [[0], [I]]`` (eq. 20-21; K1 on the *position* error,
  erratum 5; the errata are numbered as in ``docs/design.md``, "Errata, as verified");
- ``P`` from the Riccati-like equation (eq. 30)
  ``P A + A^T P + Q - P B (R^-1 - rho^-2 I) B^T P = 0``, which needs ``R <= rho^2 I`` (eq. 35)
  and reduces to the Lyapunov equation ``P A + A^T P + Q = 0`` for ``R = rho^2 I`` (erratum 7);
- the neural approximator ``f_hat = Xi Theta`` with tanh neurons
  ``xi_kj = tanh(omega_k^T q2 + m_j)`` (eq. 9-13, erratum 3);
- the control ``u_bar = Mt^-1 (q_d'' - K1 e1 - K2 e2 + u0 - f_hat)`` (eq. 27) with
  ``u0 = -R^-1 B^T P e`` (eq. 29) and the adaptation ``Theta' = +eta Xi^T B^T P e`` (eq. 28 with
  the sign that cancels the cross term of eq. 26, erratum 4).

The controller runs every ``h`` seconds with the wrench held in between; which ``(rho, h)`` pairs
that sampling keeps stable is :mod:`baselines.sampled` (erratum 8).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from coop_env import wrap_angle

__all__ = [
    "PAPER_K1",
    "PAPER_K2",
    "PAPER_Q",
    "PAPER_P",
    "PAPER_EIGENVALUES",
    "PAPER_RHOS",
    "DEFAULT_ETA",
    "DEFAULT_GAIN_MARGIN",
    "error_dynamics",
    "critically_damped_gains",
    "solve_riccati_like",
    "HinfDesign",
    "hinf_design",
    "NeuralApproximator",
    "NNHinfController",
]

#: Section IV gains (K1 on position, K2 on velocity; erratum 5).
PAPER_K1 = np.diag([3.0, 2.0, 8.0])
PAPER_K2 = np.diag([9.0, 7.0, 5.0])
#: Section IV weight Q = diag(100 I3, 100 I3); R = rho^2 I3.
PAPER_Q = 100.0 * np.eye(6)
#: The printed P (Section IV, step 3), state order (e_X, e_Y, e_theta, e_X', e_Y', e_theta').
PAPER_P = np.array([
    [172.2222, 0, 0, 16.6667, 0, 0],
    [0, 196.4286, 0, 0, 25.0, 0],
    [0, 0, 121.25, 0, 0, 6.25],
    [16.6667, 0, 0, 7.4074, 0, 0],
    [0, 25.0, 0, 0, 10.7143, 0],
    [0, 0, 6.25, 0, 0, 11.25],
])
#: The printed eigenvalues of the nominal system A (Section IV, step 1); the pair
#: -2.5 +- 2.7839i is misprinted (s^2 + 5 s + 8 has roots -2.5 +- 1.3229i, erratum 6).
PAPER_EIGENVALUES = np.array([-0.3467, -8.6533, -2.5 + 2.7839j, -2.5 - 2.7839j, -6.7016, -0.2984])
PAPER_RHOS = (0.3, 0.1, 0.05)

#: Adaptation gain eta of eq. 23/28 (the paper gives none). With ``s = B^T P e`` the adaptation
#: is an integral action on ``s`` next to the proportional ``u0 = -s/rho^2``: per axis the
#: estimate moves at ``f_hat' = eta |xi|^2 s`` with ``|xi|^2 <= 17``. Its Euler step at the
#: control period is part of the sampled-data check (:func:`baselines.sampled.sampled_closed_loop`):
#: at 10 ms the loop with the default rho loses stability near eta = 50, so eta = 10 keeps a
#: factor 5 from that limit. On the paper task (10 ms) it cuts the steady position error about tenfold against
#: no network (3.3 cm -> 3 mm; eta = 1: 1.5 cm, eta = 30: 1.3 mm but only 1.7x from the limit).
#: The bound of eq. 34 also favours a large eta (its (1/eta) |Theta~(0)|^2 term).
DEFAULT_ETA = 10.0
#: Gain margin the default rho must keep at the control period: the loop stays stable with every
#: feedback gain scaled by up to this factor (e.g. a mass 1/g of the nominal one). 2.0 = 6 dB.
DEFAULT_GAIN_MARGIN = 2.0


# ---------------------------------------------------------------------------------- design
def _as_gain(name: str, K: Any) -> np.ndarray:
    K = np.asarray(K, dtype=float)
    if K.ndim == 1:
        K = np.diag(K)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ValueError(f"{name} must be a finite 3x3 matrix or a length-3 diagonal, got shape "
                         f"{K.shape}")
    return K


def critically_damped_gains(bandwidth: float) -> tuple[np.ndarray, np.ndarray]:
    """``K1 = w^2 I``, ``K2 = 2 w I``: the error dynamics ``e'' + K2 e' + K1 e = 0`` (eq. 21) with a
    double pole at ``-w`` on every axis, ``w = bandwidth`` (rad/s). The paper's gains (Section IV)
    put the slowest pole at -0.30 rad/s."""
    if isinstance(bandwidth, bool) or not isinstance(bandwidth, (int, float, np.integer, np.floating)) \
            or not np.isfinite(bandwidth) or bandwidth <= 0:
        raise ValueError(f"bandwidth must be a finite number > 0 (rad/s), got {bandwidth!r}")
    w = float(bandwidth)
    return w * w * np.eye(3), 2.0 * w * np.eye(3)


def error_dynamics(K1: Any = PAPER_K1, K2: Any = PAPER_K2) -> tuple[np.ndarray, np.ndarray]:
    """``A = [[0, I], [-K1, -K2]]`` and ``B = [[0], [I]]`` of the tracking-error system (eq. 21).

    ``K1`` multiplies the position error and ``K2`` the velocity error (eq. 19, 21 and 27; eq. 8
    swaps the names, erratum 5). Raises ``ValueError`` when ``A`` is not Hurwitz."""
    K1, K2 = _as_gain("K1", K1), _as_gain("K2", K2)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-K1, -K2]])
    B = np.vstack([np.zeros((3, 3)), np.eye(3)])
    if np.max(np.linalg.eigvals(A).real) >= 0:
        raise ValueError(f"K1, K2 must make A = [[0, I], [-K1, -K2]] Hurwitz (eq. 21); "
                         f"eigenvalues {np.linalg.eigvals(A)}")
    return A, B


def _sym(name: str, M: Any, n: int) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    if M.ndim == 0:
        M = float(M) * np.eye(n)
    elif M.ndim == 1:
        M = np.diag(M)
    if M.shape != (n, n) or not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be a finite {n}x{n} matrix, got shape {M.shape}")
    if not np.allclose(M, M.T, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise ValueError(f"{name} must be symmetric")
    return 0.5 * (M + M.T)


def solve_riccati_like(A: np.ndarray, B: np.ndarray, Q: Any, R: Any, rho: float) -> np.ndarray:
    """Solve eq. 30, ``P A + A^T P + Q - P B (R^-1 - rho^-2 I) B^T P = 0``, for ``P = P^T > 0``.

    With ``S = R^-1 - rho^-2 I``: ``R <= rho^2 I`` (eq. 35) is ``S >= 0``. Writing
    ``S = L L^T`` over its positive eigenvalues turns eq. 30 into the standard ARE with input
    matrix ``B L`` and unit weight (``scipy.linalg.solve_continuous_are``); ``S = 0``
    (``R = rho^2 I``, the paper's choice) is the Lyapunov equation ``P A + A^T P + Q = 0``
    (``solve_continuous_lyapunov``). Raises ``ValueError`` for ``rho <= 0``, ``R`` not positive
    definite, ``R > rho^2 I`` in some direction, or weights for which no positive-definite
    stabilising ``P`` exists."""
    if isinstance(rho, bool) or not isinstance(rho, (int, float, np.floating)) or not (
            np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho must be a positive finite number (Remark 1: rho > 0), got {rho!r}")
    n, m = B.shape
    Q = _sym("Q", Q, n)
    R = _sym("R", R, m)
    r_eig = np.linalg.eigvalsh(R)
    if r_eig.min() <= 0:
        raise ValueError(f"R must be positive definite (eq. 29), eigenvalues {r_eig}")
    if r_eig.max() > rho**2 * (1 + 1e-9):
        raise ValueError(f"R must satisfy R <= rho^2 I (eq. 35): largest eigenvalue of R "
                         f"{r_eig.max():.6g} > rho^2 = {rho**2:.6g} (rho={rho})")
    S = np.linalg.inv(R) - np.eye(m) / rho**2
    s_eig, V = np.linalg.eigh(0.5 * (S + S.T))
    tol = 1e-10 * max(1.0, np.abs(s_eig).max())
    keep = s_eig > tol
    try:
        if not np.any(keep):
            P = sla.solve_continuous_lyapunov(A.T, -Q)
        else:
            L = V[:, keep] * np.sqrt(s_eig[keep])
            P = sla.solve_continuous_are(A, B @ L, Q, np.eye(int(keep.sum())))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"eq. 30 has no stabilising solution for these weights (rho={rho}): "
                         f"{exc}") from exc
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)):
        raise ValueError(f"eq. 30 has no finite solution for these weights (rho={rho})")
    res = P @ A + A.T @ P + Q - P @ B @ S @ B.T @ P
    if np.abs(res).max() > 1e-6 * max(1.0, np.abs(P).max(), np.abs(Q).max()):
        raise ValueError(f"eq. 30: solver residual {np.abs(res).max():.3g} too large (rho={rho})")
    p_eig = np.linalg.eigvalsh(P)
    if p_eig.min() <= 1e-12 * max(1.0, p_eig.max()):
        raise ValueError(f"eq. 30 has no positive-definite solution for these weights "
                         f"(rho={rho}): eigenvalues of P {p_eig}; Q must be positive definite")
    return P


@dataclass(frozen=True)
class HinfDesign:
    """An H-infinity design (design procedure steps 1-3): gains, weights, ``A``, ``B``, ``P``."""

    K1: np.ndarray
    K2: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    rho: float
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)

    @property
    def u0_gain(self) -> np.ndarray:
        """``R^-1 B^T P`` (3, 6): ``u0 = -u0_gain e`` (eq. 29)."""
        return np.linalg.solve(self.R, self.B.T @ self.P)

    @property
    def total_gain(self) -> np.ndarray:
        """``[K1 K2] + R^-1 B^T P`` (3, 6): the commanded acceleration is ``q_d'' - total_gain e
        - f_hat`` (eq. 27 with eq. 29)."""
        return np.hstack([self.K1, self.K2]) + self.u0_gain

    @property
    def nominal_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A`` (the paper's listed 'eigenvalues of the nominal system')."""
        return _sorted(np.linalg.eigvals(self.A))

    @property
    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A - B R^-1 B^T P``: the error dynamics under ``u0`` (eq. 20, 29)."""
        return _sorted(np.linalg.eigvals(self.A - self.B @ self.u0_gain))

    def to_dict(self) -> dict[str, Any]:
        def cplx(z):
            return [[float(np.real(x)), float(np.imag(x))] for x in z]
        return {"rho": self.rho, "K1": self.K1.tolist(), "K2": self.K2.tolist(),
                "Q": self.Q.tolist(), "R": self.R.tolist(), "P": self.P.tolist(),
                "nominal_eigenvalues": cplx(self.nominal_eigenvalues),
                "closed_loop_eigenvalues": cplx(self.closed_loop_eigenvalues)}


def _sorted(z: np.ndarray) -> np.ndarray:
    return z[np.lexsort((np.imag(z), np.real(z)))]


def hinf_design(rho: float = 0.3, K1: Any = PAPER_K1, K2: Any = PAPER_K2, Q: Any = PAPER_Q,
                R: Any = None) -> HinfDesign:
    """Design procedure of Section III-A, steps 1-3: ``A, B`` (eq. 21) and ``P`` (eq. 30).

    ``R`` defaults to ``rho^2 I`` (Section IV); any ``R <= rho^2 I`` (eq. 35) is accepted."""
    A, B = error_dynamics(K1, K2)
    R = rho**2 * np.eye(3) if R is None else R
    P = solve_riccati_like(A, B, Q, R, rho)
    return HinfDesign(_as_gain("K1", K1), _as_gain("K2", K2), _sym("Q", Q, 6), _sym("R", R, 3),
                      float(rho), A, B, P)


# ---------------------------------------------------------------------------------- network
class NeuralApproximator:
    """Fixed-basis tanh network ``f_hat = Xi Theta`` (eq. 9-13).

    Axis ``k`` (X, Y, theta) has ``n_neurons`` neurons ``xi_kj = tanh(omega_k^T q2 + m_j)``,
    ``m_j = bias_start + bias_step (j - 1)`` (paper: 17 neurons, ``m_j = -4 + 0.5 (j-1)``,
    ``omega_k = (1, 1, 1)``; erratum 3 for the printed formula). ``omega`` is a length-3 vector
    shared by all axes or a (3, 3) matrix whose row k is ``omega_k``; ``width`` scales the input
    (``tanh(width omega^T q2 + m_j)``)."""

    def __init__(self, n_neurons: int = 17, bias_start: float = -4.0, bias_step: float = 0.5,
                 omega: Any = (1.0, 1.0, 1.0), width: float = 1.0):
        if isinstance(n_neurons, bool) or not isinstance(n_neurons, (int, np.integer)) or \
                n_neurons < 1:
            raise ValueError(f"n_neurons must be a positive int, got {n_neurons!r}")
        om = np.asarray(omega, dtype=float)
        if om.shape == (3,):
            om = np.tile(om, (3, 1))
        if om.shape != (3, 3) or not np.all(np.isfinite(om)):
            raise ValueError(f"omega must be a length-3 vector or a 3x3 matrix, got {om.shape}")
        if not (np.isfinite(width) and width > 0):
            raise ValueError(f"width must be a positive number, got {width!r}")
        self.n_neurons = int(n_neurons)
        self.biases = bias_start + bias_step * np.arange(self.n_neurons)
        self.omega = om * float(width)

    def features(self, q2: np.ndarray) -> np.ndarray:
        """``xi`` (B, 3, p) at world velocities ``q2`` (B, 3) (eq. 11-12)."""
        s = np.asarray(q2, float) @ self.omega.T  # (B, 3): omega_k^T q2
        return np.tanh(s[..., None] + self.biases)

    def predict(self, xi: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``f_hat = Xi Theta`` (B, 3) from features (B, 3, p) and weights (B, 3, p) (eq. 13)."""
        return np.einsum("bkp,bkp->bk", xi, theta)


class NNHinfController:
    """The generalized controller of Theorem 1 for ``num_envs`` environments at once.

    ``wrench(q, v, qd, dqd, ddqd)`` returns the world-frame ``u_bar`` (B, 3) of eq. 27 with
    ``u0`` of eq. 29 and remembers ``e`` and ``Xi``; ``adapt(dt, active)`` then advances the
    weights by one explicit Euler step of eq. 28, ``Theta += dt eta Xi^T B^T P e`` (erratum 4
    sign; ``adaptation_sign=-1`` is the wrong sign, kept for the test that it diverges), only for
    the environments in ``active``. Optional boundedness modifications (off by default, as in
    the paper): ``leakage`` sigma adds ``-sigma eta Theta`` (sigma-modification) and
    ``theta_bound`` projects each axis' weights onto the ball ``|theta_k| <= theta_bound``.

    ``use_nn=False`` drops ``f_hat`` (the ``pd-lp`` ablation). ``mass``/``inertia`` are the
    nominal values of ``Mt`` (scalars or (B,)); ``feedforward`` (B, 3), if given to
    ``wrench``, is a known world-frame friction wrench to cancel (the oracle)."""

    def __init__(self, design: HinfDesign, mass: Any, inertia: Any, num_envs: int = 1,
                 eta: float = DEFAULT_ETA, approximator: NeuralApproximator | None = None,
                 use_nn: bool = True, leakage: float = 0.0, theta_bound: float | None = None,
                 adaptation_sign: float = 1.0):
        if not (np.isfinite(eta) and eta >= 0):
            raise ValueError(f"eta must be a non-negative number, got {eta!r}")
        if not (np.isfinite(leakage) and leakage >= 0):
            raise ValueError(f"leakage must be a non-negative number, got {leakage!r}")
        if theta_bound is not None and not theta_bound > 0:
            raise ValueError(f"theta_bound must be positive or None, got {theta_bound!r}")
        if adaptation_sign not in (1.0, -1.0, 1, -1):
            raise ValueError(f"adaptation_sign must be +1 or -1, got {adaptation_sign!r}")
        self.design = design
        self.B = int(num_envs)
        self.mass = np.broadcast_to(np.asarray(mass, float), (self.B,)).copy()
        self.inertia = np.broadcast_to(np.asarray(inertia, float), (self.B,)).copy()
        self.eta = float(eta)
        self.net = approximator if approximator is not None else NeuralApproximator()
        self.use_nn = bool(use_nn)
        self.leakage = float(leakage)
        self.theta_bound = theta_bound
        self.adaptation_sign = float(adaptation_sign)
        self.theta = np.zeros((self.B, 3, self.net.n_neurons))
        self._Kt = design.total_gain  # (3, 6)
        self._BtP = design.B.T @ design.P  # (3, 6)
        self._e = np.zeros((self.B, 6))
        self._xi = np.zeros((self.B, 3, self.net.n_neurons))
        self.f_hat = np.zeros((self.B, 3))

    def reset(self, env_ids: Any = None) -> None:
        """``Theta(0) = 0`` (Section IV) for ``env_ids`` (default all)."""
        if env_ids is None:
            self.theta[:] = 0.0
        else:
            self.theta[np.atleast_1d(env_ids)] = 0.0

    def tracking_error(self, q, v, qd, dqd) -> np.ndarray:
        """``e = (q1 - q_d, q2 - q_d')`` (B, 6) (eq. 7, 16); the orientation error is wrapped."""
        e = np.empty((len(q), 6))
        e[:, :3] = q - qd
        e[:, 2] = wrap_angle(e[:, 2])
        e[:, 3:] = v - dqd
        return e

    def wrench(self, q: np.ndarray, v: np.ndarray, qd: np.ndarray, dqd: np.ndarray,
               ddqd: np.ndarray, feedforward: np.ndarray | None = None,
               mass: np.ndarray | None = None, inertia: np.ndarray | None = None) -> np.ndarray:
        """``u_bar = Mt^-1 (q_d'' - K1 e1 - K2 e2 + u0 - f_hat)`` (eq. 27, 29), world frame (B, 3).

        All arguments are (B, 3) world-frame arrays. ``feedforward`` (a known friction wrench,
        world frame) replaces ``f_hat``: ``u_bar = Mt^-1 (...) - feedforward``."""
        e = self.tracking_error(q, v, qd, dqd)
        self._e = e
        acc = ddqd - e @ self._Kt.T  # q_d'' - K1 e1 - K2 e2 + u0
        if self.use_nn:
            self._xi = self.net.features(v)
            self.f_hat = self.net.predict(self._xi, self.theta)
            acc = acc - self.f_hat
        m = self.mass if mass is None else mass
        inert = self.inertia if inertia is None else inertia
        u = np.empty_like(acc)
        u[:, 0] = m * acc[:, 0]
        u[:, 1] = m * acc[:, 1]
        u[:, 2] = inert * acc[:, 2]
        if feedforward is not None:
            u -= feedforward
        return u

    def adapt(self, dt: float, active: np.ndarray | None = None) -> None:
        """One Euler step of eq. 28, ``Theta += dt eta Xi^T B^T P e``, for envs in ``active``
        (bool (B,), default all), using the ``e`` and ``Xi`` of the last :meth:`wrench`."""
        if not self.use_nn or self.eta == 0.0:
            return
        s = self._e @ self._BtP.T  # (B, 3) = B^T P e
        dtheta = self.adaptation_sign * self.eta * self._xi * s[..., None]
        if self.leakage:
            dtheta -= self.leakage * self.eta * self.theta
        if active is None:
            self.theta += dt * dtheta
        else:
            self.theta[active] += dt * dtheta[active]
        if self.theta_bound is not None:
            nrm = np.linalg.norm(self.theta, axis=-1, keepdims=True)
            self.theta *= np.minimum(1.0, self.theta_bound / np.maximum(nrm, 1e-300))
