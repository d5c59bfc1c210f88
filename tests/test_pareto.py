"""``coop-push pareto`` (train/experiments/pareto.py): job list, resuming, dominance, bad input, a tiny sweep."""

import json

import pytest

from train.cli import main
from train.experiments.pareto import dominance, jobs, pareto, run_dir


def _agg(err, force):
    return {"rms_pos_err": {"iqm": err}, "mean_max_normal": {"iqm": force}}


def test_bad_input_names_the_option(tmp_path):
    with pytest.raises(ValueError, match="force weight must be .* >= 0"):
        pareto(tmp_path, weights=[0.0, -0.2])
    with pytest.raises(ValueError, match="method must be one of"):
        pareto(tmp_path, methods=["ppo"])
    with pytest.raises(ValueError, match="preset must be one of"):
        pareto(tmp_path, presets=["moon"])
    assert main(["pareto", "--weights", "-1", "--out", str(tmp_path)]) == 2


def test_finished_runs_are_skipped_and_started_ones_resumed(tmp_path):
    args = (tmp_path, ["paper"], ["centralized-wrench"], [0.0, 2.0], [0], 100, [], ["--n-envs", "2"])
    assert len(jobs(*args)) == 2
    for w, done, interrupted in ((0.0, 100, False), (2.0, 50, True)):
        d = run_dir(tmp_path, "paper", "centralized-wrench", w, 0)
        d.mkdir(parents=True)
        (d / "config.json").write_text(json.dumps({"timesteps_done": done, "interrupted": interrupted}))
    (todo,) = jobs(*args)
    assert todo[0] == run_dir(tmp_path, "paper", "centralized-wrench", 2.0, 0)
    assert todo[1][:2] == ["train", "--resume"] and "--n-envs" not in todo[1]
    fresh = jobs(tmp_path, ["pressure"], ["centralized-wrench-residual"], [0.5], [3], 100, [], [])[0][1]
    assert fresh[fresh.index("--force-weight") + 1] == "0.5" and "--residual" in fresh


def test_dominance_needs_planner_tracking_and_oracle_force():
    points = {"baseline": _agg(0.004, 7.0), "oracle": _agg(0.004, 6.0)}
    learned = {"a": {0.0: _agg(0.002, 9.0), 1.0: _agg(0.0039, 6.2)},
               "b": {0.0: _agg(0.002, 9.0)}, "c": {0.0: _agg(0.005, 5.0)}}
    d = dominance(points, learned)
    assert d["a"]["dominates"] and d["a"]["dominating_weights"] == [1.0]
    assert not d["b"]["dominates"] and "50 % more force" in d["b"]["verdict"]
    assert not d["c"]["dominates"] and "never reaches" in d["c"]["verdict"]


def test_tiny_sweep_writes_the_front(tmp_path):
    argv = ["pareto", "--presets", "paper", "--methods", "centralized-wrench", "--weights", "0.5", "--seeds", "0",
            "--timesteps", "128", "--episodes", "2", "--max-cycles", "30", "--bootstrap", "10",
            "--out", str(tmp_path), "--train-args",
            "--n-envs 2 --n-steps 64 --n-minibatches 2 --n-epochs 1 --net-arch 8 --eval-freq 0"]
    assert main(argv) == 0
    res = json.loads((tmp_path / "pareto.json").read_text())
    r = res["presets"]["paper"]
    assert set(r["points"]) == {"baseline", "qp", "oracle"} and "0.5" in r["learned"]["centralized-wrench"]
    assert (tmp_path / "pareto.png").stat().st_size > 0 and "| centralized-wrench | 0.5 |" in (
        tmp_path / "pareto.md").read_text()
    # the finished run is not trained again
    assert jobs(tmp_path, ["paper"], ["centralized-wrench"], [0.5], [0], 128, ["--max-cycles", "30"], []) == []



def test_cached_evaluations_are_redone_when_the_evaluated_code_changes(tmp_path, monkeypatch):
    import train.evaluation.protocol as protocol
    from train.experiments import pareto as pareto_mod

    calls = []
    key = {"seeds": [1], "code": protocol.evaluation_code_version()}

    def compute():
        calls.append(1)
        return [{"rms_pos_err": float(len(calls))}]

    path = tmp_path / "x_eval.json"
    assert pareto_mod._cached_eval(path, key, compute) == [{"rms_pos_err": 1.0}]
    assert pareto_mod._cached_eval(path, key, compute) == [{"rms_pos_err": 1.0}] and len(calls) == 1
    # another version of the code (a digest over the evaluated packages' sources) evaluates again
    monkeypatch.setattr(protocol, "_EVALUATED_CODE", ("coop_env",))
    protocol.evaluation_code_version.cache_clear()
    try:
        other = protocol.evaluation_code_version()
    finally:
        protocol.evaluation_code_version.cache_clear()
    assert other != key["code"] and len(other) == 16
    assert pareto_mod._cached_eval(path, {**key, "code": other}, compute) == [{"rms_pos_err": 2.0}]
