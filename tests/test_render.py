"""Rendering: rgb_array frames, the pressure heat map, human mode (SDL dummy) and the video CLI."""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest

import coop_env
from coop_env.render import BODY, Renderer, pressure_colormap


def stepped(n: int = 5, **cfg):
    env = coop_env.parallel_env(render_mode="rgb_array", termination=None, **cfg)
    env.reset(seed=2)
    for _ in range(n):
        env.step({a: np.array([0.3, 0.5], np.float32) for a in env.agents})
    return env


def body_pixels(env, frame: np.ndarray) -> np.ndarray:
    """Pixels near the object's centroid (inside the triangle)."""
    r = env._renderer
    c = r._px(env.core.q[0, :2]).astype(int)
    # a point between centroid and vertex A lies inside the body
    v = r._px(r._pose(env.core.body.vertices, env.core.q[0])[0])
    p = (0.6 * c + 0.4 * v).astype(int)
    return frame[p[1] - 1:p[1] + 2, p[0] - 1:p[0] + 2].reshape(-1, 3)


def test_rgb_array_frame() -> None:
    env = stepped()
    f = env.render()
    assert f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3
    assert np.all(body_pixels(env, f) == BODY)  # the object is drawn where it is
    # arrows: red (normal force) pixels exist when forces are applied
    red = (f[..., 0] > 180) & (f[..., 1] < 80) & (f[..., 2] < 80)
    assert red.sum() > 50
    env.step({a: np.array([0.3, 0.5], np.float32) for a in env.agents})
    assert not np.array_equal(f, env.render())  # the frame follows the state


def test_no_force_no_arrows() -> None:
    env = coop_env.parallel_env(render_mode="rgb_array", termination=None)
    env.reset(seed=2)
    env.step({a: np.array([-1.0, 0.0], np.float32) for a in env.agents})  # F_n = 0
    f = env.render()
    h = f.shape[0]
    red = (f[: h - 30, :, 0] > 180) & (f[: h - 30, :, 1] < 80) & (f[: h - 30, :, 2] < 80)
    assert red.sum() == 0  # only the legend arrow (bottom strip) is red


def test_pressure_heat_map() -> None:
    plain = stepped(preset="hard")
    heat = stepped(preset="hard", render_pressure=True)
    f0, f1 = plain.render(), heat.render()
    assert not np.array_equal(f0, f1)
    px = body_pixels(heat, f1)
    assert not np.any(np.all(px == BODY, axis=1))  # the flat fill is replaced by the heat map
    # heat-map colours come from the colormap
    lut = pressure_colormap(np.linspace(0, 2, 2001)).astype(int)
    d = np.abs(px[:, None, :].astype(int) - lut[None]).sum(-1).min(1)
    assert np.all(d <= 6)


def test_pressure_colormap_ends() -> None:
    c = pressure_colormap(np.array([-1.0, 0.0, 1.0, 2.0, 5.0]))
    assert c.dtype == np.uint8 and c.shape == (5, 3)
    assert c[0].tolist() == c[1].tolist() and c[3].tolist() == c[4].tolist()
    assert c[1].sum() < c[2].sum() < c[3].sum()  # darker = lower pressure


def test_centralized_and_human_modes() -> None:
    env = gym.make("CoopPush-v0", render_mode="rgb_array")
    env.reset(seed=0)
    f = env.render()
    assert f.shape == (600, 600, 3)
    human = coop_env.parallel_env(render_mode="human")
    human.reset(seed=0)
    assert human.render() is None
    human.step({a: np.zeros(2, np.float32) for a in human.agents})
    human.close()
    human.close()  # closing twice is allowed


def test_render_mode_none_warns() -> None:
    env = coop_env.parallel_env()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_renderer_rejects_unknown_mode() -> None:
    core = coop_env.CoopPushCore(num_envs=1)
    with pytest.raises(ValueError, match="render_mode"):
        Renderer(core, 0, "ansi")


def test_render_cli_writes_gif(tmp_path) -> None:
    import imageio.v2 as imageio

    from train.commands import render as cmd_render

    p = argparse.ArgumentParser()
    cmd_render.add_arguments(p)
    out = tmp_path / "clip.gif"
    args = p.parse_args(["--task", "hold", "--preset", "hard", "--policy", "random",
                         "--seconds", "0.4", "--fps", "25", "--pressure", "--out", str(out)])
    assert cmd_render.run(args) == 0
    frames = imageio.mimread(out)
    assert len(frames) == 11 and frames[0].shape[:2] == (600, 600)
    args = p.parse_args(["--out", str(tmp_path / "clip.avi"), "--seconds", "0.1"])
    assert cmd_render.run(args) == 2


def test_render_cli_writes_mp4(tmp_path) -> None:
    import imageio.v2 as imageio

    from train.commands import render as cmd_render

    p = argparse.ArgumentParser()
    cmd_render.add_arguments(p)
    out = tmp_path / "a.mp4"
    assert cmd_render.run(p.parse_args(["--out", str(out), "--seconds", "0.2"])) == 0
    frames = imageio.mimread(out)
    assert len(frames) >= 5 and frames[0].shape[2] == 3


def test_render_cli_mp4_without_ffmpeg_says_what_to_install(tmp_path, capsys, monkeypatch) -> None:
    import sys

    from train.commands import render as cmd_render

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import now fails
    p = argparse.ArgumentParser()
    cmd_render.add_arguments(p)
    assert cmd_render.run(p.parse_args(["--out", str(tmp_path / "a.mp4")])) == 2
    assert "imageio-ffmpeg" in capsys.readouterr().out
