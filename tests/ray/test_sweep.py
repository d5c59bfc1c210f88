"""``coop-push sweep``: bad input refused before any trial; a finished sweep resumed runs nothing
again; SB3 and RLlib trials write run directories that the report compares."""

import json
import time

import pytest

pytest.importorskip("ray.tune")

from conftest import TINY_RLLIB, TINY_SB3, cli  # noqa: E402

from train.config.methods import METHODS  # noqa: E402
from train.experiments.sweep import plan  # noqa: E402


@pytest.mark.parametrize("args, words", [
    (["--methods", "shared", "bogus"], ["bogus", "rllib-independent"]),
    (["--presets", "nope"], ["nope", "pressure"]),
    (["--methods", "rllib-shared", "--rllib-args", "--mode centralized"], ["centralized", "rllib"]),
    (["--train-args", "--n-envs 0"], ["n_envs"]),
    (["--seeds", "0", "0"], ["--seeds"]),
])
def test_bad_grid_refused_before_any_trial(tmp_path, args, words):
    rc, _, err = cli(["sweep", "--out", tmp_path / "s", "--quiet", *args], timeout=60)
    assert rc == 2, err
    for w in words:
        assert w in err, (w, err)
    assert not (tmp_path / "s").exists()


def test_bad_resume_and_address(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.json").write_text(json.dumps({"env_config": {}, "training": {}}))
    rc, _, err = cli(["sweep", "--resume", tmp_path], timeout=60)
    assert rc == 2 and "not a sweep directory" in err and "sweep.json" in err, err
    rc, _, err = cli(["sweep", "--resume", tmp_path / "run"], timeout=60)
    assert rc == 2 and "run directory" in err, err
    t0 = time.time()
    rc, _, err = cli(["sweep", "--address", "127.0.0.1:1", "--methods", "shared", "--presets",
                      "pressure", "--seeds", "0", "--out", tmp_path / "a"], timeout=60)
    assert rc == 2 and "127.0.0.1:1" in err and time.time() - t0 < 30, err
    assert not (tmp_path / "a").exists()


def test_plan_layout(tmp_path):
    specs = plan(["shared", "centralized-residual", "rllib-independent"], ["paper"], [4], tmp_path,
                 timesteps=100)
    assert [s["run_dir"] for s in specs] == [str(tmp_path / "paper" / f"{m}-s4") for m in
                                             ("shared", "centralized-residual", "rllib-independent")]
    assert specs[1]["argv"][:3] == ["--mode", "centralized", "--residual"]
    assert specs[2]["framework"] == "rllib" and set(METHODS) >= {s["method"] for s in specs}


def test_sweep_sb3_and_rllib_then_resume_reruns_nothing(tmp_path):
    out = tmp_path / "sw"
    args = ["sweep", "--methods", "shared", "rllib-shared", "--presets", "pressure", "--seeds", "0",
            "--timesteps", "200", "--out", out, "--analytic", "--episodes", "2", "--quiet",
            "--train-args", " ".join(TINY_SB3), "--rllib-args", " ".join([*TINY_RLLIB,
                                                                          "--num-env-runners", "0"])]
    rc, _, err = cli(args, timeout=200)
    assert rc == 0, err[-3000:]
    res = json.loads((out / "results.json").read_text())
    assert [t["status"] for t in res["trials"]] == ["finished", "finished"]
    runs = {t["method"]: out / "pressure" / f"{t['method']}-s0" for t in res["trials"]}
    stamp = {m: (d / "config.json").stat().st_mtime_ns for m, d in runs.items()}
    assert json.loads((runs["rllib-shared"] / "config.json").read_text())["training"]["framework"] == "rllib"
    assert (runs["shared"] / "model.zip").is_file()
    report = json.loads((out / "report-pressure" / "results.json").read_text())
    assert len(report["runs"]) == 2
    rc, _, err = cli(["sweep", "--resume", out, "--quiet", "--no-report"], timeout=200)
    assert rc == 0, err[-3000:]
    assert {m: (d / "config.json").stat().st_mtime_ns for m, d in runs.items()} == stamp
