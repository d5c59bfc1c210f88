"""Rendering of one environment of a :class:`~coop_env.core.CoopPushCore` (Pillow; pygame for
``human``).

A frame shows the object (optionally with its hidden pressure distribution as a heat map), the
reference pose as a ghost and the reference path over the episode, the object's trail, the contact
points with their friction cones (``|F_t| <= mu_f F_n``, Section II) and the applied normal (red)
and tangential (green) force arrows, scaled by ``F_scale`` (``f_max``, or 30 N when unbounded;
arrows are capped at twice the reference length).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from . import trajectories as traj
from .layout import cone_edges

__all__ = ["Renderer", "pressure_colormap"]

BG = (246, 246, 242)
GRID = (225, 225, 220)
PATH = (70, 130, 200)
TRAIL = (150, 150, 150)
BODY = (240, 170, 60)
OUTLINE = (90, 60, 20)
GHOST = (70, 130, 200, 70)
GHOST_LINE = (70, 130, 200, 200)
CONE = (60, 170, 90, 60)
NORMAL = (210, 40, 40)
TANGENT = (30, 150, 60)
TEXT = (30, 30, 30)

#: inferno-like anchors for the pressure heat map (value / mean pressure in [0, 2])
_CMAP = np.array([[0, 0, 4], [87, 16, 110], [188, 55, 84], [249, 142, 9], [252, 255, 164]],
                 dtype=float)


def pressure_colormap(v: np.ndarray) -> np.ndarray:
    """Map relative pressure ``v = p / mean(p)`` (clipped to [0, 2]) to RGB uint8 (..., 3)."""
    x = np.clip(np.asarray(v, float) / 2.0, 0.0, 1.0) * (len(_CMAP) - 1)
    i = np.minimum(x.astype(int), len(_CMAP) - 2)
    f = (x - i)[..., None]
    return (_CMAP[i] * (1 - f) + _CMAP[i + 1] * f).astype(np.uint8)


class Renderer:
    """Draws environment ``env_index`` of ``core``; ``render()`` returns an (H, W, 3) uint8 array
    (``rgb_array``) or shows it in a pygame window and returns ``None`` (``human``).

    ``pressure`` (default ``core.cfg.render_pressure``) draws the support pressure ``p(r)`` (the
    hidden friction, ``core.fields``) as a heat map relative to its mean.
    """

    def __init__(self, core: Any, env_index: int = 0, render_mode: str = "rgb_array",
                 size: int = 600, pressure: bool | None = None):
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        self.core, self.i, self.mode = core, int(env_index), render_mode
        self.size = int(size)
        self.pressure = core.cfg.render_pressure if pressure is None else bool(pressure)
        self.fps = 1.0 / core.cfg.control_dt
        self._params: np.ndarray | None = None
        self._last_step = 0
        self._trail: list[tuple[float, float]] = []
        self._font = ImageFont.load_default(size=max(10, self.size // 45))
        self._screen = None
        self._clock = None
        q = core.quad
        self._quad_pts, self._quad_areas = q.points, q.areas

    # ------------------------------------------------------------------ view
    def reset(self) -> None:
        """Forget the trail and the cached view (called on env reset)."""
        self._params = None
        self._last_step = 0
        self._trail = []

    def _update_view(self) -> None:
        core, i = self.core, self.i
        params = core.params[i]
        step = int(core.steps[i])
        new_episode = step < self._last_step
        self._last_step = step
        if not new_episode and self._params is not None and np.array_equal(params, self._params):
            return
        self._params = params.copy()
        self._trail = []
        T = core.cfg.max_cycles * core.cfg.control_dt
        ts = np.linspace(0.0, T, 400)
        qd = traj.evaluate(np.broadcast_to(params, (len(ts), *params.shape)), ts)[0]
        self._path = qd[:, :2]
        self._fit(core.q[i, :2][None])

    def _fit(self, extra: np.ndarray) -> None:
        """Square view holding the reference path and the points ``extra`` (M, 2)."""
        pts = np.vstack([self._path, extra])
        pad = self.core.body.radius + 0.06
        lo, hi = pts.min(0) - pad, pts.max(0) + pad
        span = float(max(hi - lo))
        centre = 0.5 * (lo + hi)
        self._lo = centre - span / 2
        self._scale = self.size / span  # px per metre

    def _px(self, xy: np.ndarray) -> np.ndarray:
        """World (..., 2) -> pixel (..., 2) coordinates (y up)."""
        p = (np.asarray(xy) - self._lo) * self._scale
        return np.stack([p[..., 0], self.size - p[..., 1]], axis=-1)

    @staticmethod
    def _pose(vertices: np.ndarray, q: np.ndarray) -> np.ndarray:
        c, s = np.cos(q[2]), np.sin(q[2])
        return vertices @ np.array([[c, s], [-s, c]]) + q[:2]

    # ------------------------------------------------------------------ drawing
    def frame(self) -> np.ndarray:
        """The current frame, (size, size, 3) uint8."""
        core, i, S = self.core, self.i, self.size
        self._update_view()
        q = core.q[i].copy()
        if not np.all(np.isfinite(q)):
            q = np.zeros(3)
        if not self._trail or self._trail[-1] != (q[0], q[1]):
            self._trail.append((float(q[0]), float(q[1])))
        margin = core.body.radius * self._scale
        p = self._px(q[:2])
        if np.any(p < margin) or np.any(p > S - margin):  # the object left the view: widen it
            self._fit(np.array(self._trail))
        qd = core.reference()[0][i]
        img = Image.new("RGB", (S, S), BG)
        d = ImageDraw.Draw(img)
        self._grid(d)
        d.line([tuple(p) for p in self._px(self._path)], fill=PATH, width=2)
        if len(self._trail) > 1:
            d.line([tuple(p) for p in self._px(np.array(self._trail))], fill=TRAIL, width=1)

        body = core.body.vertices
        poly = self._px(self._pose(body, q))
        ghost = self._px(self._pose(body, qd))
        c, s = np.cos(q[2]), np.sin(q[2])
        rot = np.array([[c, s], [-s, c]])
        g = core.grasp
        pts_w = g.points @ rot + q[:2]
        n_w, t_w = g.normals @ rot, g.tangents @ rot
        mu_f = float(core.mu_f_true[i])
        body_px = core.body.radius * self._scale
        cone_len = max(0.45 * body_px, 18.0)
        ref_len = self._ref_len()  # arrow length (px) at F = F_scale
        dot = float(np.clip(0.05 * body_px, 2.0, 4.0))
        pc = self._px(pts_w)
        # image y is flipped: directions in pixels
        npx = np.stack([n_w[:, 0], -n_w[:, 1]], 1)
        tpx = np.stack([t_w[:, 0], -t_w[:, 1]], 1)

        over = Image.new("RGBA", (S, S), (0, 0, 0, 0))
        od = ImageDraw.Draw(over)
        od.polygon([tuple(p) for p in ghost], fill=GHOST, outline=GHOST_LINE)
        # cone edges n +- mu_f t as direction pairs (the columns 2k, 2k+1 of cone_edges), drawn
        # outward from the contact (the finger pushes along them)
        nt = np.empty((2, 2 * len(pc)))
        nt[:, 0::2], nt[:, 1::2] = npx.T, tpx.T
        edges = -cone_edges(nt, mu_f)
        for k in range(len(pc)):
            e1, e2 = edges[:, 2 * k], edges[:, 2 * k + 1]
            e1, e2 = e1 / np.linalg.norm(e1), e2 / np.linalg.norm(e2)
            od.polygon([tuple(pc[k]), tuple(pc[k] + cone_len * e1), tuple(pc[k] + cone_len * e2)],
                       fill=CONE)
        img = Image.alpha_composite(img.convert("RGBA"), over).convert("RGB")
        d = ImageDraw.Draw(img)
        if self.pressure and core.fields[i] is not None:
            self._heatmap(img, poly, q)
            d.polygon([tuple(p) for p in poly], outline=OUTLINE)
        else:
            d.polygon([tuple(p) for p in poly], fill=BODY, outline=OUTLINE)
        cen = self._px(q[:2])
        head = self._px(q[:2] + 0.5 * core.body.radius * np.array([np.cos(q[2]), np.sin(q[2])]))
        d.line([tuple(cen), tuple(head)], fill=OUTLINE, width=2)
        r = dot - 1
        d.ellipse([cen[0] - r, cen[1] - r, cen[0] + r, cen[1] + r], fill=OUTLINE)

        fs = core.cfg.force_scale
        forces = core.forces[i]
        for k in range(len(pc)):
            fn, ft = float(forces[k, 0]), float(forces[k, 1])
            ln = min(2.0, fn / fs) * ref_len
            if ln > 1.0:  # normal force pushes along +n: arrow ends at the contact
                self._arrow(d, pc[k] - ln * npx[k], pc[k], NORMAL)
            lt = float(np.clip(ft / fs, -2.0, 2.0)) * ref_len
            if abs(lt) > 1.0:
                start = pc[k] - 4 * npx[k]
                self._arrow(d, start, start + lt * tpx[k], TANGENT)
            d.ellipse([pc[k][0] - dot, pc[k][1] - dot, pc[k][0] + dot, pc[k][1] + dot],
                      fill=(20, 20, 20))
        self._hud(img, d, q, qd, forces)
        return np.asarray(img, dtype=np.uint8)

    def _ref_len(self) -> float:
        return max(0.9 * self.core.body.radius * self._scale, 40.0)

    def _grid(self, d: ImageDraw.ImageDraw) -> None:
        step = 0.1 if self.size / self._scale < 1.2 else 0.5
        x0 = np.ceil(self._lo[0] / step) * step
        y0 = np.ceil(self._lo[1] / step) * step
        span = self.size / self._scale
        for x in np.arange(x0, self._lo[0] + span, step):
            px = (x - self._lo[0]) * self._scale
            d.line([(px, 0), (px, self.size)], fill=GRID)
        for y in np.arange(y0, self._lo[1] + span, step):
            py = self.size - (y - self._lo[1]) * self._scale
            d.line([(0, py), (self.size, py)], fill=GRID)

    @staticmethod
    def _arrow(d: ImageDraw.ImageDraw, a: np.ndarray, b: np.ndarray, color) -> None:
        d.line([tuple(a), tuple(b)], fill=color, width=3)
        v = b - a
        L = float(np.hypot(*v))
        if L < 1e-9:
            return
        u = v / L
        w = np.array([-u[1], u[0]])
        h = min(10.0, 0.4 * L)
        d.polygon([tuple(b), tuple(b - h * u + 0.5 * h * w), tuple(b - h * u - 0.5 * h * w)],
                  fill=color)

    def _heatmap(self, img: Image.Image, poly: np.ndarray, q: np.ndarray) -> None:
        """Pressure ``p(r)`` (relative to its mean over the body) inside the body polygon."""
        field = self.core.fields[self.i]
        x0, y0 = np.floor(poly.min(0)).astype(int)
        x1, y1 = np.ceil(poly.max(0)).astype(int)
        x0, y0 = max(x0, 0), max(y0, 0)
        x1, y1 = min(x1, self.size - 1), min(y1, self.size - 1)
        if x1 <= x0 or y1 <= y0:
            return
        px, py = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
        wx = px / self._scale + self._lo[0]
        wy = (self.size - py) / self._scale + self._lo[1]
        c, s = np.cos(q[2]), np.sin(q[2])
        dx, dy = wx - q[0], wy - q[1]
        r = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)  # body frame
        v = self.core.body.vertices
        e = np.roll(v, -1, axis=0) - v
        inside = np.ones(r.shape[:2], bool)
        for k in range(len(v)):
            inside &= (e[k, 0] * (r[..., 1] - v[k, 1]) - e[k, 1] * (r[..., 0] - v[k, 0])) >= 0
        dq = field.density(self._quad_pts)
        mean = float((dq * self._quad_areas).sum() / self._quad_areas.sum())
        rgb = pressure_colormap(field.density(r) / mean)
        tile = Image.fromarray(rgb, "RGB")
        mask = Image.fromarray((inside * 255).astype(np.uint8), "L")
        img.paste(tile, (int(x0), int(y0)), mask)

    def _hud(self, img: Image.Image, d: ImageDraw.ImageDraw, q: np.ndarray, qd: np.ndarray, forces) -> None:
        core, i = self.core, self.i
        ep = float(np.hypot(*(q[:2] - qd[:2])))
        eth = float((q[2] - qd[2] + np.pi) % (2 * np.pi) - np.pi)
        lines = [f"t = {core.t[i]:.2f} s   {core.cfg.task} / {core.cfg.preset}",
                 f"|e_p| = {100 * ep:.1f} cm   e_th = {eth:+.3f} rad",
                 f"max F_n = {float(forces[:, 0].max()):.1f} N"
                 + ("   pressure heat map" if self.pressure else "")]
        d.multiline_text((8, 6), "\n".join(lines), fill=TEXT, font=self._font)
        # force scale bar: F_scale
        L = self._ref_len()
        y = self.size - 14
        self._arrow(d, np.array([10.0, y]), np.array([10.0 + L, y]), NORMAL)
        d.text((16 + L, y - 8), f"{core.cfg.force_scale:g} N", fill=TEXT, font=self._font)
        if self.pressure:  # colour bar of p / mean(p)
            w, h = 120, 10
            x0, y0 = self.size - w - 10, self.size - 30
            bar = pressure_colormap(np.linspace(0.0, 2.0, w))[None].repeat(h, 0)
            img.paste(Image.fromarray(bar, "RGB"), (x0, y0))
            d.text((x0, y0 + h + 1), "0    p / mean(p)    2", fill=TEXT, font=self._font)

    # ------------------------------------------------------------------ output
    def render(self) -> np.ndarray | None:
        frame = self.frame()
        if self.mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        try:
            import pygame
        except ImportError as exc:
            raise ImportError("render_mode='human' needs pygame: pip install pygame "
                              "(or coop-push[test]); 'rgb_array' works without it") from exc

        if self._screen is None:
            pygame.init()
            pygame.display.init()
            self._screen = pygame.display.set_mode((self.size, self.size))
            pygame.display.set_caption("coop-push")
            self._clock = pygame.time.Clock()
        surf = pygame.surfarray.make_surface(np.ascontiguousarray(frame.swapaxes(0, 1)))
        self._screen.blit(surf, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            pygame.quit()
            self._screen = None
