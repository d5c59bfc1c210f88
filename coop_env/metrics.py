"""The per-episode metrics of the evaluation protocol (docs/design.md, "Metrics"), accumulated step
by step over a batch of environments: one definition for ``coop-push evaluate``, the TorchRL env
(``("episode", <metric>)``) and the BenchMARL logs.

Per episode: ``rms_pos_err`` (m) and ``rms_theta_err`` (rad), the RMS of the tracking errors over
the control steps of the episode; ``mean_max_normal`` and ``peak_normal`` (N), the mean and the
peak over steps of ``max_i F_in`` (the paper's objective, eq. 2); ``final_pos_err`` and
``final_theta_err`` at the last step; ``success`` (1.0 when the final errors are below
:data:`SUCCESS_POS` and :data:`SUCCESS_THETA` and the episode was not terminated); ``return``
(sum of rewards); plus ``length`` (steps) and ``terminated``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["METRICS", "HIGHER_IS_BETTER", "SUCCESS_POS", "SUCCESS_THETA", "EpisodeMetrics"]

#: the metrics of one episode, in report order
METRICS = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal", "final_pos_err",
           "final_theta_err", "success", "return")
#: True where a higher value is better (used by reports)
HIGHER_IS_BETTER = {m: m in ("success", "return") for m in METRICS}
#: success thresholds on the final position (m) and orientation (rad) errors
SUCCESS_POS, SUCCESS_THETA = 0.01, 0.05


class EpisodeMetrics:
    """Running metrics of the current episode of each of ``num_envs`` environments.

    :meth:`update` adds one control step (the core's step ``info``, reward and terminated flags)
    for the environments in ``active`` (default: all); :meth:`values` gives every metric of the
    episodes so far (at an episode's last step: that episode's metrics); :meth:`reset` starts new
    episodes. Before the first step of an episode the final errors are NaN."""

    def __init__(self, num_envs: int):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        self.num_envs = int(num_envs)
        B = self.num_envs
        self.length = np.zeros(B, dtype=np.int64)
        self.terminated = np.zeros(B, dtype=bool)
        self._sq_pos, self._sq_theta = np.zeros(B), np.zeros(B)
        self._sum_normal, self._peak_normal, self._return = np.zeros(B), np.zeros(B), np.zeros(B)
        self._final_pos, self._final_theta = np.full(B, np.nan), np.full(B, np.nan)

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        """Start new episodes in ``env_ids`` (default: every environment)."""
        ids = slice(None) if env_ids is None else np.asarray(env_ids)
        self.length[ids] = 0
        self.terminated[ids] = False
        for a in (self._sq_pos, self._sq_theta, self._sum_normal, self._peak_normal, self._return):
            a[ids] = 0.0
        self._final_pos[ids] = np.nan
        self._final_theta[ids] = np.nan

    def update(self, info: Mapping[str, np.ndarray], reward: np.ndarray, terminated: np.ndarray,
               active: np.ndarray | None = None) -> None:
        """Add one step: ``info`` of :meth:`coop_env.CoopPushCore.step` (``pos_err``, ``theta_err``,
        ``max_normal``, each ``(B,)``), the rewards and terminated flags ``(B,)``; environments outside
        ``active`` (a ``(B,)`` bool mask) are left as they are."""
        act = np.ones(self.num_envs, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        ep, eth, fmax = info["pos_err"], np.abs(info["theta_err"]), info["max_normal"]
        self.length += act
        self._sq_pos += np.where(act, ep**2, 0.0)
        self._sq_theta += np.where(act, eth**2, 0.0)
        self._sum_normal += np.where(act, fmax, 0.0)
        self._peak_normal = np.where(act, np.maximum(self._peak_normal, fmax), self._peak_normal)
        self._return += np.where(act, reward, 0.0)
        self._final_pos = np.where(act, ep, self._final_pos)
        self._final_theta = np.where(act, eth, self._final_theta)
        self.terminated |= act & np.asarray(terminated, dtype=bool)

    def values(self) -> dict[str, np.ndarray]:
        """Every metric of :data:`METRICS` (float arrays ``(B,)``), plus ``length`` and ``terminated``."""
        n = np.maximum(self.length, 1)
        success = (self._final_pos < SUCCESS_POS) & (self._final_theta < SUCCESS_THETA) & ~self.terminated
        return {"rms_pos_err": np.sqrt(self._sq_pos / n), "rms_theta_err": np.sqrt(self._sq_theta / n),
                "mean_max_normal": self._sum_normal / n, "peak_normal": self._peak_normal.copy(),
                "final_pos_err": self._final_pos.copy(), "final_theta_err": self._final_theta.copy(),
                "success": success.astype(float), "return": self._return.copy(),
                "length": self.length.copy(), "terminated": self.terminated.copy()}
