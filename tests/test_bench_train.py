"""``coop-push bench --train``: the training benchmark's figures, early stop and curves (tiny budgets)."""

from __future__ import annotations

import json

import train.bench.training as bt
from train.cli import main


def test_bench_train_quick_json(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(bt, "_planner_rms", lambda cfg, seeds: 1.0)  # any policy tracks this well
    rc = main(["bench", "--train", "--quick", "--json", "--max-steps", "1024", "--eval-freq", "512",
               "--runs-dir", str(tmp_path)])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    run = res["recipes"]["fast"]["runs"][0]
    # reached at the first evaluation, so training stopped there (early stop on the planner's level)
    assert run["steps_to_planner"] == run["env_steps"] <= 1024
    assert 0 < run["seconds_to_planner"] <= run["train_wall_s"] + 0.01
    assert run["env_steps_per_s"] > 0 and run["curve"][0]["rms_pos_err"] <= 1.0
    assert res["targets"]["env_steps_per_s"]["threshold"] == 40_000
    assert (tmp_path / "fast-s0" / "eval_log.csv").exists()


def test_bench_train_curves_without_stop(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(bt, "_planner_rms", lambda cfg, seeds: 1.0)
    png = tmp_path / "curves.png"
    rc = main(["bench", "--train", "--quick", "--recipes", "fast", "legacy", "--max-steps", "1024",
               "--eval-freq", "512", "--curves", str(png)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "legacy" in out and "logical CPUs" in out and "threads: numba" in out  # the machine it ran on
    data = json.loads(png.with_suffix(".json").read_text())
    for recipe in ("fast", "legacy"):
        run = data["recipes"][recipe]["runs"][0]
        assert run["env_steps"] >= 1024 and len(run["curve"]) >= 2  # trained on past the planner
        # the rollouts and the updates split the training time: each alone is faster than both
        assert 0 < run["update_percent"] < 100
        assert run["env_steps_per_s"] < min(run["rollout_steps_per_s"], run["update_steps_per_s"])
    assert png.stat().st_size > 1000
    # re-plot (and merge) from the saved data, no training
    merged = tmp_path / "merged.png"
    rc = main(["bench", "--train", "--from-json", str(png.with_suffix(".json")), "--curves", str(merged)])
    assert rc == 0 and merged.stat().st_size > 1000
    assert set(json.loads(merged.with_suffix(".json").read_text())["recipes"]) == {"fast", "legacy"}


def test_bench_train_rejects_bad_budget(capsys):
    assert main(["bench", "--train", "--max-steps", "0"]) == 2
    assert "--max-steps" in capsys.readouterr().err
