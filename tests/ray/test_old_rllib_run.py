"""An RLlib run directory written by an earlier version still loads, evaluates and resumes, with the
numbers it gave then (``tests/data/old_runs/rllib-shared``: ``coop-push rllib --mode shared --timesteps
200 --checkpoint-freq 200 --num-env-runners 0 --max-cycles 40 --train-batch-size 200
--minibatch-size 100 --num-epochs 1 --net-arch 8,8 --seed 5`` at commit 5921931; its
``config.json`` spells ``num_epochs`` and names the algorithm; see tests/test_old_runs.py). RLlib's
training after a restore is not deterministic (two resumes of this checkpoint with that version
differ), so after resuming only the run's state and its evaluation are checked."""

import json
import shutil
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray.rllib")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_old_runs import DATA, EXPECTED, assert_close, evaluate  # noqa: E402

from train.cli import main  # noqa: E402
from train.runs.run_dir import read_run  # noqa: E402


def test_an_old_rllib_run_evaluates_and_resumes_as_it_did(tmp_path):
    d = tmp_path / "rllib-shared"
    shutil.copytree(DATA / "rllib-shared", d)
    run = read_run(d)
    assert run.framework == "rllib" and run.method.name == "rllib-shared"
    assert run.settings.n_epochs == 1 and "num_epochs" in run.meta["training"]  # the old spelling read
    want = EXPECTED["rllib-shared"]
    assert_close(evaluate(d), want["evaluate"], rtol=1e-5)
    assert main(["rllib", "--resume", str(d), "--timesteps", str(want["resumed_to"]), "--quiet"]) == 0
    meta = json.loads((d / "config.json").read_text())
    assert meta["timesteps_done"] == meta["checkpoint_step"] == want["resumed_to"]
    assert meta["training"]["n_epochs"] == 1 and meta["training"]["framework"] == "rllib"
    assert [e["length"] for e in evaluate(d)]  # the resumed run evaluates
