"""The exact friction parameters of an episode: what ``reset(options=...)`` sets and
``friction_params()`` reads back (keys :data:`FRICTION_OPTIONS`), for :class:`coop_env.core.CoopPushCore`.

The draw of the hidden friction itself is the presets' (``presets.py``), in the reset kernel; these
options replace it, after the draw (so the random streams are unchanged), for the envs being reset.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .friction import PressureField
from .task_kernels import fit_fields, set_friction

__all__ = ["FRICTION_OPTIONS", "FrictionParams", "PressureFields"]

#: the friction parameters ``reset(options=...)`` sets and ``friction_params()`` reads: key -> meaning, range
FRICTION_OPTIONS: dict[str, str] = {
    "mu": "table (support) friction coefficient; finite, > 0",
    "pressure_coef": "log-polynomial coefficients c (5,) of the pressure field exp(c . (x, y, x^2, xy, y^2) / "
                     "radius) (1 + lam . r); finite, kept exactly (the field must stay positive)",
    "pressure_centre": "centre of pressure (2,), body frame, metres; strictly inside the body, reachable by a "
                       "positive field (without pressure_coef the drawn coefficients are weakened as needed)",
    "force_scale": "friction force scale s_F (the paper preset's); finite, > 0",
    "torque_scale": "friction torque scale s_T (the paper preset's); finite, > 0",
    "mu_f_scale": "finger friction scale (true mu_f = mu_f x scale; the hard preset's); finite, > 0",
    "mass_scale": "mass and inertia scale (the hard preset's); finite, > 0",
}
_VECTOR_OPTIONS = {"pressure_coef": 5, "pressure_centre": 2}


class FrictionParams:
    """The friction options of a core (mixed into ``CoopPushCore``; reads its arrays ``mu``, ``sF``,
    ``sT``, ``_coef``, ``_centre``, the scales, the polygon ``_vx``, ``_vy`` and the bundles)."""

    def friction_params(self, env_ids: Any = None) -> dict[str, np.ndarray]:
        """The hidden friction of envs ``env_ids`` (default all), one row per env, keys
        ``FRICTION_OPTIONS``: ``reset(env_ids=ids, options=core.friction_params(ids))`` gives the
        same friction again."""
        ids = np.arange(self.num_envs) if env_ids is None else np.atleast_1d(np.asarray(env_ids))
        if ids.dtype == np.bool_:
            ids = np.flatnonzero(ids)
        return {"mu": self.mu[ids].copy(), "pressure_coef": self._coef[ids].copy(),
                "pressure_centre": self._centre[ids].copy(), "force_scale": self.sF[ids].copy(),
                "torque_scale": self.sT[ids].copy(), "mu_f_scale": self._mu_f_scale[ids].copy(),
                "mass_scale": self._mass_scale[ids].copy()}

    def _friction_options(self, options: Any, n: int) -> dict[str, np.ndarray]:
        """Validated ``reset`` options as float arrays with one row per env being reset."""
        if options is None:
            return {}
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict with keys from {sorted(FRICTION_OPTIONS)} or None, "
                             f"got {type(options).__name__}")
        unknown = set(options) - set(FRICTION_OPTIONS)
        if unknown:
            raise ValueError(f"reset options: unknown keys {sorted(unknown)}; allowed keys are "
                             f"{sorted(FRICTION_OPTIONS)}")
        out = {}
        for key, val in options.items():
            width = _VECTOR_OPTIONS.get(key)
            try:
                a = np.array(val, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"options[{key!r}] must be numbers: {FRICTION_OPTIONS[key]}; got {val!r}") from None
            shapes = [(), (n,)] if width is None else [(width,), (n, width)]
            if a.shape not in shapes:
                raise ValueError(f"options[{key!r}] must have shape {' or '.join(map(str, shapes))} "
                                 f"(one row per env being reset), got {a.shape}")
            if not np.isfinite(a).all():
                raise ValueError(f"options[{key!r}] must be finite: {FRICTION_OPTIONS[key]}; got {val!r}")
            if width is None and (a <= 0).any():
                raise ValueError(f"options[{key!r}] must be > 0: {FRICTION_OPTIONS[key]}; got {val!r}")
            out[key] = np.ascontiguousarray(np.broadcast_to(a, (n,) if width is None else (n, width)))
        if "pressure_centre" in out:
            c = out["pressure_centre"]
            vx, vy = self._vx, self._vy
            ex, ey = np.roll(vx, -1) - vx, np.roll(vy, -1) - vy
            side = ex[None] * (c[:, 1:2] - vy[None]) - ey[None] * (c[:, 0:1] - vx[None])  # (n, edges)
            orient = np.sign(np.sum(vx * np.roll(vy, -1) - np.roll(vx, -1) * vy))
            inside = (side * orient > 0).all(axis=1)
            if not inside.all():
                raise ValueError(f"options['pressure_centre'] must lie strictly inside the body (vertices "
                                 f"{np.round(self.cfg.body.vertices, 4).tolist()} m); got "
                                 f"{c[~inside][0].tolist()}")
        if "pressure_coef" in out or "pressure_centre" in out:
            # reachability, checked before anything changes: as given, or uniform-tilted when the
            # drawn coefficients may be weakened
            coef = out.get("pressure_coef", np.zeros((n, 5)))
            centre = out.get("pressure_centre", np.zeros((n, 2)))
            att = self._fit(coef, centre, np.full(n, True))[0]
            if (att < 0).any():
                j = int(np.flatnonzero(att < 0)[0])
                raise ValueError(f"options: no positive pressure field has coefficients {coef[j].tolist()} "
                                 f"and centre of pressure {centre[j].tolist()} (move the centre towards the "
                                 f"centroid or weaken pressure_coef)")
        return out

    def _fit(self, coef: np.ndarray, centre: np.ndarray, exact: np.ndarray):
        n, K = coef.shape[0], self.quad.n_cells
        out_coef, out_lam, loads = np.empty((n, 5)), np.empty((n, 2)), np.empty((n, K))
        att = fit_fields(np.ascontiguousarray(coef), np.ascontiguousarray(centre), exact, self._geo, out_coef,
                         out_lam, loads)
        return att, out_coef, out_lam, loads

    def _set_friction(self, ids: np.ndarray, opts: dict[str, np.ndarray], bad: np.ndarray) -> None:
        """Override the drawn friction of ``ids`` with the validated ``opts``."""
        cur = self.friction_params(ids)
        cur.update(opts)
        exact = np.full(len(ids), "pressure_coef" in opts or "pressure_centre" not in opts)
        att, coef, lam, loads = self._fit(cur["pressure_coef"], cur["pressure_centre"], exact)
        if (att < 0).any():
            raise RuntimeError(f"no positive pressure field for envs {ids[att < 0].tolist()}")
        vals = np.stack([cur["mu"], cur["force_scale"], cur["torque_scale"], cur["mu_f_scale"],
                         cur["mass_scale"], cur["pressure_centre"][:, 0], cur["pressure_centre"][:, 1]], axis=1)
        set_friction(ids, vals, loads, coef, lam, self._geo, self._fr, bad)


class PressureFields:
    """Read-only sequence of the envs' pressure fields (for rendering and tests)."""

    def __init__(self, core: Any):
        self._core = core

    def __len__(self) -> int:
        return self._core.num_envs

    def __getitem__(self, i: int) -> PressureField:
        c = self._core
        return PressureField(c._coef[i].copy(), c._lam[i].copy(), c.body.radius)
