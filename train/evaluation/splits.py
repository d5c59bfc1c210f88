"""The evaluation splits: ``id`` (the preset's friction draws, as in training) and ``ood`` (held-out).

``ood`` (:func:`ood_options`) overrides each episode's hidden friction through
``CoopPushCore.reset(options=...)`` with values outside every training draw: the held-out ranges the
preset carries (``coop_env.presets.Preset.held_out``; a preset that gives none is held out on
``coop_env.presets.DEFAULT_OOD``). For the built-in presets: table friction ``mu`` in [0.15, 0.3] or
[0.7, 0.9] (training: U[0.3, 0.7] on ``pressure``/``hard``, 0.5 on ``none``/``paper``), the centre of
pressure offset by 0.25-0.35 of the body radius toward a vertex, held by an exponential pressure ramp
(training: at the centroid, or within 0.2 of the radius on ``hard``), on ``paper`` the friction force
and torque scales in [0.3, 0.45] or [1.6, 1.8] (training U[0.5, 1.5]) with its ``mu`` 0.5 kept, on
``hard`` the finger friction and mass scales in [0.65, 0.75] or [1.25, 1.35] (training U[0.8, 1.2]).
The OOD values of episode ``k`` come from a generator seeded by its evaluation seed alone, so every
method meets the same held-out episodes; the rest of the episode (reference, start) is that of the
``id`` split. The *generalisation gap* of a method is ``IQM(ood) - IQM(id)`` per metric
(:func:`train.evaluation.statistics.generalisation_gap`); ``both`` reports the two splits.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coop_env import CoopPushCore, EnvConfig
from coop_env.presets import PRESET_REGISTRY

__all__ = ["SPLITS", "ood_options", "split_options", "describe_held_out"]

SPLITS = ("id", "ood", "both")
#: strength of the log-linear pressure ramp that holds the offset centre (``pressure_coef``)
OOD_PRESSURE_GRADIENT = 3.0
_OOD_STREAM = 0x00D  # first word of the per-episode OOD generator's seed

def ood_options(cfg: EnvConfig, seeds: list[int]) -> dict[str, np.ndarray]:
    """The held-out friction of the ``ood`` split for episodes ``seeds`` (rows in that order): the
    ``CoopPushCore.reset(options=...)`` dictionary of the held-out ranges of ``cfg.preset``
    (``Preset.held_out``, in their order). Episode ``k``'s values depend on ``seeds[k]`` only; ``mu``
    alternates between its intervals (even ``k`` the first), the other options pick an interval at
    random."""
    ranges = PRESET_REGISTRY[cfg.preset].held_out()
    keys = tuple(ranges)
    radius = float(cfg.body.radius)
    lo_c, hi_c = ranges["pressure_centre"][0] if "pressure_centre" in ranges else (0.0, 0.0)
    dirs = _centre_directions(cfg, hi_c) if "pressure_centre" in keys else np.zeros((1, 2))
    out: dict[str, list[Any]] = {k: [] for k in keys}
    if "pressure_centre" in keys:
        out["pressure_coef"] = []
    for k, seed in enumerate(seeds):
        rng = np.random.default_rng([_OOD_STREAM, int(seed)])
        for key in keys:
            iv = ranges[key]
            if key == "pressure_centre":
                d = dirs[int(rng.integers(len(dirs)))]
                out[key].append(rng.uniform(lo_c, hi_c) * radius * d)
                out["pressure_coef"].append(_ramp(d))
                continue
            j = k % len(iv) if key == "mu" else int(rng.integers(len(iv)))
            out[key].append(rng.uniform(*iv[j]))
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def _ramp(d: np.ndarray) -> np.ndarray:
    """Log-pressure coefficients of the exponential ramp ``exp(OOD_PRESSURE_GRADIENT d . r / radius)``."""
    return np.array([OOD_PRESSURE_GRADIENT * d[0], OOD_PRESSURE_GRADIENT * d[1], 0.0, 0.0, 0.0])


def _centre_directions(cfg: EnvConfig, offset: float) -> np.ndarray:
    """Unit directions toward the body's vertices along which a positive pressure field (the ramp of
    :func:`_ramp`) puts the centre of pressure ``offset`` radii from the centroid (checked by the
    core's own validation of ``reset(options=...)``)."""
    core = CoopPushCore(1, config=cfg)
    verts = np.asarray(cfg.body.vertices, dtype=float)
    dirs = []
    for v in verts[np.argsort(-np.linalg.norm(verts, axis=1))]:
        d = v / np.linalg.norm(v)
        try:
            core.reset(seed=0, options={"pressure_coef": _ramp(d),
                                        "pressure_centre": offset * float(cfg.body.radius) * d})
        except ValueError:
            continue
        dirs.append(d)
    if not dirs:
        raise ValueError(f"no direction of this body holds a centre of pressure {offset} radii off "
                         "the centroid (the ood split's pressure_centre range)")
    return np.array(dirs)


def describe_held_out(preset: str) -> str:
    """The held-out ranges of ``preset`` in words, for reports (``"`mu` in [0.15, 0.3] or [0.7, 0.9],
    `pressure_centre` 0.25-0.35 of the body radius"``)."""
    parts = []
    for key, ivs in PRESET_REGISTRY[preset].held_out().items():
        if key == "pressure_centre":
            parts.append(f"`{key}` {ivs[0][0]:g}-{ivs[0][1]:g} of the body radius")
        else:
            parts.append(f"`{key}` in " + " or ".join(f"[{lo:g}, {hi:g}]" for lo, hi in ivs))
    return ", ".join(parts)


def split_options(split: str, cfg: EnvConfig, seeds: list[int]) -> dict[str, np.ndarray] | None:
    """``reset`` options of evaluation split ``split`` (``id``: ``None``, ``ood``: :func:`ood_options`)."""
    if split not in SPLITS[:2]:
        raise ValueError(f"split must be one of {SPLITS[:2]} here, got {split!r}")
    return ood_options(cfg, seeds) if split == "ood" else None
