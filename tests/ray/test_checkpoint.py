"""Whole checkpoints (train/runs/checkpoint.py): a kill at any moment leaves the last complete
checkpoint loadable as one. Needs no Ray (runs in the main suite too)."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT, TINY_SB3, cli, popen, stop

from train.runs.checkpoint import commit, is_run_dir, latest

WRITER = r"""
import sys, time
from pathlib import Path
from train.runs.checkpoint import commit
run = Path(sys.argv[1])
step = int(sys.argv[2])
def write(d):
    for name in ("a.bin", "b.bin", "c.bin"):
        (d / name).write_bytes(str(step).encode() * 20000)  # ~100 kB each, slow enough to be hit
        time.sleep(0.002)
while True:
    step += 1
    commit(run, write, {"env_config": {}, "training": {}, "timesteps_done": step}, step,
           top_level=("a.bin",))
"""


def _check_whole(run):
    meta, d = latest(run)
    step = meta["checkpoint_step"]
    inner = json.loads((d / "config.json").read_text())
    assert inner["checkpoint_step"] == step == meta["timesteps_done"]
    for name in ("a.bin", "b.bin", "c.bin"):
        assert (d / name).read_bytes() == str(step).encode() * 20000, name
    return step


def test_commit_survives_kills_at_random_moments(tmp_path):
    run = tmp_path / "run"
    rng = random.Random(0)
    step = 0
    for _ in range(8):
        p = subprocess.Popen([sys.executable, "-c", WRITER, str(run), str(step)], cwd=ROOT)
        try:
            deadline = time.time() + 60  # wait for progress (a loaded machine starts Python slowly)
            while time.time() < deadline:
                try:
                    if latest(run)[0]["checkpoint_step"] > step:
                        break
                except (FileNotFoundError, ValueError, KeyError, json.JSONDecodeError):
                    pass
                time.sleep(0.01)
            time.sleep(rng.uniform(0.0, 0.3))
        finally:
            p.send_signal(signal.SIGKILL)
            p.wait()
        new = _check_whole(run)
        assert new >= step
        step = new
    assert step >= 8
    # the pointed-to checkpoint, at most one renamed but not yet pointed to, at most one not yet pruned
    assert len([d for d in (run / "checkpoints").iterdir() if not d.name.startswith(".tmp")]) <= 3


def test_commit_failure_keeps_previous_checkpoint(tmp_path):
    run = tmp_path / "run"
    commit(run, lambda d: (d / "x").write_text("1"), {"timesteps_done": 1}, 1)

    def broken(d):
        (d / "x").write_text("2")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        commit(run, broken, {"timesteps_done": 2}, 2)
    meta, d = latest(run)
    assert meta["timesteps_done"] == 1 and (d / "x").read_text() == "1"
    assert not any(p.name.startswith(".tmp") for p in (run / "checkpoints").iterdir())
    assert not is_run_dir(tmp_path)  # no config.json with env_config/training


def test_sb3_run_killed_at_random_moments_loads_whole_checkpoint(tmp_path):
    """Kill ``coop-push train`` at random moments: model, statistics and config.json of the last
    checkpoint belong to the same step; the run loads without unpickling and resumes."""
    from train.learners.frameworks import load_policy

    run = tmp_path / "sb3"
    rng = random.Random(1)
    args = ["train", "--mode", "shared", "--timesteps", "100000", "--seed", "3",
            "--checkpoint-freq", "100", *TINY_SB3]
    last = -1
    for k in range(2):
        p = popen(args + (["--out", run] if k == 0 else ["--resume", run]))
        try:
            deadline = time.time() + 90
            while time.time() < deadline and p.poll() is None:
                if (run / "config.json").exists() and \
                        json.loads((run / "config.json").read_text())["timesteps_done"] > last:
                    break
                time.sleep(0.05)
            time.sleep(rng.uniform(0.0, 1.0))
        finally:
            os.killpg(p.pid, signal.SIGKILL)
            stop(p)
        meta, d = latest(run)
        assert meta["timesteps_done"] > last
        last = meta["timesteps_done"]
        inner = json.loads((d / "config.json").read_text())
        assert inner["sb3_num_timesteps"] == meta["sb3_num_timesteps"]
        with np.load(d / "normalization.npz", allow_pickle=False) as z:
            # VecNormalize counts every slot observation it normalised: steps + reset rows
            rows = float(z["obs_count"])
        slots = meta["sb3_num_timesteps"]
        assert slots <= rows <= slots + 2 * 3 * 50, (rows, slots)
        pol = load_policy(run)
        assert pol.act_batch(np.zeros((1, 3, 21)), np.zeros((1, 22))).shape == (1, 3, 2)
    rc, _, err = cli(["train", "--resume", run, "--timesteps", str(last + 100), "--quiet",
                      "--no-progress"], timeout=120)
    assert rc == 0, err[-2000:]
    assert latest(run)[0]["timesteps_done"] >= last + 100


def test_install_restores_a_copied_checkpoint(tmp_path):
    """A checkpoint copied elsewhere (Ray Tune's copy on another node) becomes a run again."""
    import shutil

    src = tmp_path / "a"
    meta = {"env_config": {}, "training": {}, "timesteps_done": 7}
    commit(src, lambda d: (d / "model.zip").write_text("w7"), meta, 7, top_level=("model.zip",))
    copy = tmp_path / "tune-copy"
    shutil.copytree(latest(src)[1], copy)
    from train.runs.checkpoint import install

    install(copy, tmp_path / "b", top_level=("model.zip",))
    m, d = latest(tmp_path / "b")
    assert m["timesteps_done"] == 7 and (d / "model.zip").read_text() == "w7"
    assert (tmp_path / "b" / "model.zip").read_text() == "w7" and is_run_dir(tmp_path / "b")
