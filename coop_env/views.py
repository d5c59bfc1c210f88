"""What every view of the core shares: the spaces (:func:`action_box`, :func:`observation_box`), the
validation of actions (:func:`as_real_array`) and the single-environment methods
(:class:`SingleCoreView`: ``state``, ``render``, ``close``, pickling without the renderer).

The PettingZoo (``parallel.py``), Gymnasium (``centralized.py``), vector (``vector.py``) and TorchRL
(``torchrl_env.py``) views import them from here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from .config import EnvConfig
from .layout import ACTION_DIM

__all__ = ["action_box", "observation_box", "as_real_array", "SingleCoreView"]

#: numpy dtype kinds accepted as actions: signed/unsigned integers and floats (real numbers)
_REAL_KINDS = frozenset("iuf")


def action_box(cfg: EnvConfig, n: int = 1) -> spaces.Box:
    """The action space of one finger (``n = 1``) or of ``n`` fingers concatenated.

    Normalised mode: ``Box(-1, 1, (2n,))``; ``a0`` -> ``F_n = F_max (a0 + 1) / 2`` and ``a1`` ->
    ``F_t = a1 mu_f F_n`` (Section II constraints; out-of-range values are clipped). Force mode:
    ``(F_n, F_t)`` in newtons, ``F_n`` in ``[0, F_max]`` (``inf`` if unbounded), ``F_t`` unbounded
    (clipped to the friction cone ``|F_t| <= mu_f F_n`` by the simulator)."""
    if cfg.action_mode == "normalized":
        return spaces.Box(-1.0, 1.0, (ACTION_DIM * n,), np.float32)
    hi = np.inf if cfg.f_max is None else cfg.f_max
    low = np.tile(np.array([0.0, -np.inf], np.float32), n)
    high = np.tile(np.array([hi, np.inf], np.float32), n)
    return spaces.Box(low, high, dtype=np.float32)


def observation_box(dim: int) -> spaces.Box:
    """``Box(-inf, inf, (dim,), float32)``: an observation or state of ``dim`` entries."""
    return spaces.Box(-np.inf, np.inf, (dim,), np.float32)


def as_real_array(x: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``x`` as a finite real array of ``shape``, else ``TypeError`` (dtype) or ``ValueError``
    (shape, NaN/inf) naming ``what`` and what was expected. Never copies a float64 array."""
    if type(x) is np.ndarray:
        a = x
    elif isinstance(x, (str, bytes)):
        a = None
    else:
        try:
            a = np.asarray(x)
        except (TypeError, ValueError):  # ragged sequences and the like
            raise ValueError(f"{what}: expected a real numeric array of shape {shape}, got "
                             f"{x!r}") from None
    if a is None or a.dtype.kind not in _REAL_KINDS:
        got = type(x).__name__ if a is None else f"dtype {a.dtype}"
        raise TypeError(f"{what}: expected a real numeric array of shape {shape}, got {got}")
    if a.shape != shape:
        raise ValueError(f"{what}: expected shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{what}: expected finite values, got {a.tolist()} (NaN or inf)")
    return a


class SingleCoreView:
    """``state``, ``render``, ``close`` and pickling shared by the single-environment views of a
    ``CoopPushCore(num_envs=1)`` (needs ``core``, ``render_mode``, ``_renderer``)."""

    _render_hint = "the constructor"

    def state(self) -> np.ndarray:
        """Global state ``(state_dim(N),)``, world frame (:func:`coop_env.layout.state_layout`)."""
        return self.core.state()[0]

    def render(self) -> np.ndarray | None:
        """``rgb_array``: an (H, W, 3) uint8 frame; ``human``: draws to a pygame window."""
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called with render_mode=None; pass render_mode="
                                  f"'rgb_array' or 'human' to {self._render_hint}")
            return None
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer(self.core, 0, self.render_mode)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without the renderer (a window or frame buffer; made again by ``render``)."""
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
