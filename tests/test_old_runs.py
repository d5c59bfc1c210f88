"""Run directories written by an earlier version still load, evaluate and resume, with the numbers
they gave then.

``tests/data/old_runs/`` holds tiny runs written by ``coop-push train`` at commit 5921931, before
``train/`` was laid out by job (and ``config.json`` said nothing of the framework of an SB3 run):
``sb3-ctde`` (``--mode ctde``) and ``sb3-wrench-residual`` (``--mode centralized --action wrench
--residual``), both ``--timesteps 256 --n-envs 2 --n-steps 64 --n-minibatches 2 --n-epochs 1
--net-arch 8,8 --eval-freq 128 --eval-episodes 2 --checkpoint-freq 256 --max-cycles 40 --seed 5``
(the checkpoint's files and logs; the top-level copies and the pickles for SB3 users left out). The
RLlib run beside them is tested in ``tests/ray/test_old_rllib_run.py``. ``expected.json``: what that
version's ``coop-push evaluate --episodes 2`` gave for each, and again after ``coop-push train
--resume DIR --timesteps 512`` (the metric columns of ``eval_log.csv`` too). The same machine gives
the same numbers bit for bit; the tolerances allow for another CPU's float rounding in torch.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from train.cli import main
from train.learners.frameworks import load_policy
from train.runs.run_dir import read_run

DATA = Path(__file__).resolve().parent / "data" / "old_runs"
EXPECTED = json.loads((DATA / "expected.json").read_text())
KEYS = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "return", "length")


def evaluate(run: Path) -> list[dict[str, float]]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["evaluate", "--policy", str(run), "--episodes", "2", "--json"]) == 0
    return [{k: e[k] for k in KEYS} for e in json.loads(buf.getvalue())["episodes"]]


def assert_close(got: list[dict[str, float]], want: list[dict[str, float]], rtol: float) -> None:
    assert [g["length"] for g in got] == [w["length"] for w in want]
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose([g[k] for k in KEYS], [w[k] for k in KEYS], rtol=rtol, atol=1e-6)


@pytest.fixture(params=["sb3-ctde", "sb3-wrench-residual"])
def old_run(request, tmp_path) -> tuple[str, Path]:
    d = tmp_path / request.param
    shutil.copytree(DATA / request.param, d)
    return request.param, d


def test_an_old_run_is_read_as_an_sb3_run_of_its_method(old_run):
    name, d = old_run
    run = read_run(d)
    assert "framework" not in run.meta["training"] and run.framework == "sb3"
    assert run.method.name == {"sb3-ctde": "ctde", "sb3-wrench-residual": "centralized-wrench-residual"}[name]
    assert run.label == run.method.name  # the default force weight: the method's name in reports


def test_an_old_run_evaluates_as_it_did(old_run):
    name, d = old_run
    assert_close(evaluate(d), EXPECTED[name]["evaluate"], rtol=1e-5)


def test_an_old_run_in_the_flat_layout_evaluates_as_it_did(old_run):
    """Runs written before whole checkpoints kept their files at the top level."""
    name, d = old_run
    ckpt = read_run(d).checkpoint
    for f in ckpt.iterdir():
        shutil.copy(f, d / f.name)
    meta = json.loads((d / "config.json").read_text())
    for k in ("checkpoint", "checkpoint_step", "saved_at"):
        meta.pop(k)
    (d / "config.json").write_text(json.dumps(meta))
    shutil.rmtree(d / "checkpoints")
    assert read_run(d).checkpoint == d
    assert_close(evaluate(d), EXPECTED[name]["evaluate"], rtol=1e-5)
    assert load_policy(d).name == name


def test_an_old_run_resumes_to_the_same_numbers(old_run):
    name, d = old_run
    want = EXPECTED[name]
    assert main(["train", "--resume", str(d), "--timesteps", str(want["resumed_to"]), "--quiet",
                 "--no-progress"]) == 0
    meta = json.loads((d / "config.json").read_text())
    assert meta["timesteps_done"] == want["resumed_to"] and meta["training"]["framework"] == "sb3"
    rows = (d / "eval_log.csv").read_text().splitlines()
    head = rows[0].split(",")
    got = [{h: float(x) for h, x in zip(head, r.split(","), strict=True) if h in want["eval_log"][0]}
           for r in rows[1:]]
    assert [r["env_steps"] for r in got] == [r["env_steps"] for r in want["eval_log"]]
    for g, w in zip(got, want["eval_log"], strict=True):  # the old rows kept, the new ones as then
        np.testing.assert_allclose([g[k] for k in w], [w[k] for k in w], rtol=1e-3, atol=1e-5)
    assert_close(evaluate(d), want["evaluate_resumed"], rtol=1e-3)
