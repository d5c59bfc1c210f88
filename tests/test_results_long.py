"""docs/results_long.sh (the commands it issues, through a recording `coop-push` on PATH) and the
tracking-against-force plot of comparison reports (train.reports.plots.tradeoff_plot,
docs/results_long_plot.py)."""
from __future__ import annotations

import importlib.util
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from script_sandbox import script_sandbox

from coop_env.trajectories import TASKS
from train.config.methods import METHODS
from train.reports.plots import tradeoff_plot, tradeoff_points

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "results_long.sh"
SPEC = importlib.util.spec_from_file_location("results_long_plot", ROOT / "docs" / "results_long_plot.py")
results_long_plot = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(results_long_plot)

# records its arguments, one call per line, arguments separated by '|'
RECORDER = """#!/usr/bin/env bash
(IFS='|'; echo "$*") >> "$COOP_PUSH_LOG"
"""


@pytest.fixture
def sandbox(tmp_path):
    run = script_sandbox(tmp_path, SCRIPT, RECORDER)
    return tmp_path, lambda **kw: [line.split("|") for line in run(**kw)]


def test_script_parses_and_names_exist():
    assert subprocess.run(["bash", "-n", str(SCRIPT)]).returncode == 0
    text = SCRIPT.read_text()
    assert set(re.findall(r"--method ([A-Za-z0-9._-]+)", text)) <= set(METHODS)
    assert set(re.search(r"\$\{TASKS:-([^}]*)\}", text).group(1).split()) <= set(TASKS)


def test_residual_part_trains_each_seed_then_compares_and_skips_finished_runs(sandbox):
    root, run = sandbox
    out = root / "out"
    done = out / "hold-pressure" / "shared-residual-s1"
    done.mkdir(parents=True)
    (done / "config.json").write_text(json.dumps({"timesteps_done": 4096}))
    calls = run(OUT=str(out), PARTS="residual", RESIDUALS="default", SEEDS="0 1", RESIDUAL_STEPS="4096")
    assert [c[0] for c in calls] == ["train", "train", "compare", "train", "compare"]
    for c, (task, seed) in zip((calls[0], calls[1], calls[3]), (("circle", 0), ("circle", 1), ("hold", 0)),
                               strict=True):
        assert c[c.index("--method") + 1] == "shared-residual" and c[c.index("--task") + 1] == task
        assert c[c.index("--seed") + 1] == str(seed) and c[c.index("--timesteps") + 1] == "4096"
        assert c[c.index("--eval-freq") + 1] == "2048"  # validated twice
        assert c[c.index("--out") + 1] == f"{out}/{task}-pressure/shared-residual-s{seed}"
    compare = calls[4]
    assert compare[compare.index("--split") + 1] == "both" and "oracle" in compare
    log = (out / "times.log").read_text()
    assert "start residual default circle" in log and "end residual default hold" in log
    assert "--log-std-init" not in sum(calls, [])


def test_residual_variants_get_their_flags_and_their_own_directories(sandbox):
    root, run = sandbox
    out = root / "out"
    calls = run(OUT=str(out), PARTS="residual", SEEDS="3", RESIDUAL_STEPS="4096", TASKS="circle")
    assert [c[0] for c in calls] == ["train", "compare", "train", "compare"]  # default, then std2
    quiet, compare = calls[2], calls[3]
    assert quiet[quiet.index("--log-std-init") + 1] == "-2.0"
    assert quiet[quiet.index("--out") + 1] == f"{out}/circle-pressure-std2/shared-residual-s3"
    assert compare[1] == f"{out}/circle-pressure-std2/shared-residual-s*"  # the glob matched nothing here
    assert compare[-1] == f"{out}/circle-pressure-std2/report"
    with pytest.raises(subprocess.CalledProcessError):
        run(OUT=str(out), PARTS="residual", RESIDUALS="std9")


def test_probes_pass_the_memory_json_as_one_argument(sandbox):
    root, run = sandbox
    calls = run(OUT=str(root / "out"), PARTS="probes", PROBES="shared-f1-mem", PROBE_SEEDS="2",
                PROBE_STEPS="8192", PROBE_TASKS="hold")
    train, compare = calls
    assert train[train.index("--memory") + 1] == '{"integral_tau": 0.5, "last_force": true}'
    assert train[train.index("--force-weight") + 1] == "1.0" and train[train.index("--seed") + 1] == "2"
    assert train[train.index("--task") + 1] == "hold"
    assert "--allow-reward-difference" in compare and compare[-1] == f"{root}/out/probes/shared-f1-mem/hold/report"


def test_probes_run_on_circle_and_hold_by_default(sandbox):
    root, run = sandbox
    calls = run(OUT=str(root / "out"), PARTS="probes", PROBE_SEEDS="0", PROBE_STEPS="8192")
    assert [(c[0], c[c.index("--task") + 1] if "--task" in c else None) for c in calls] == [
        ("train", "circle"), ("compare", None), ("train", "hold"), ("compare", None)] * 2
    lstm = calls[4]  # the second default probe: the per-finger LSTM policy at force weight 0.5
    assert lstm[lstm.index("--method") + 1] == "shared-lstm" and lstm[lstm.index("--force-weight") + 1] == "0.5"
    assert lstm[lstm.index("--out") + 1] == f"{root}/out/probes/shared-lstm-f0.5/circle/s0"


def test_win_part_trains_every_cell_with_memory_then_compares_each(sandbox):
    root, run = sandbox
    out = root / "out"
    calls = run(OUT=str(out), PARTS="win", WIN_SEEDS="0 1", WIN_STEPS="8192", WIN_TASKS="figure8",
                WIN_PRESETS="pressure paper", WIN_METHODS="centralized-mem")
    assert [c[0] for c in calls] == ["train", "train", "compare"] * 2
    first = calls[0]
    assert first[first.index("--mode") + 1] == "centralized" and "--memory" in first
    assert first[first.index("--task") + 1] == "figure8" and first[first.index("--preset") + 1] == "pressure"
    assert first[first.index("--out") + 1] == f"{out}/win/figure8-pressure/centralized-mem-s0"
    assert calls[3][calls[3].index("--preset") + 1] == "paper"
    assert calls[5][-1] == f"{out}/win/figure8-paper/report" and "oracle" in calls[5]


def test_win_part_runs_the_lstm_with_the_linear_learning_rate_schedule(sandbox):
    root, run = sandbox
    calls = run(OUT=str(root / "out"), PARTS="win", WIN_SEEDS="0", WIN_STEPS="8192", WIN_TASKS="circle",
                WIN_PRESETS="pressure", WIN_METHODS="centralized-lstm-lin")
    first = calls[0]
    assert first[first.index("--method") + 1] == "centralized-lstm-lin"
    assert first[first.index("--out") + 1] == f"{root}/out/win/circle-pressure/centralized-lstm-lin-s0"


def test_memory_part_trains_both_modes_with_and_without_memory(sandbox):
    root, run = sandbox
    calls = run(OUT=str(root / "out"), PARTS="memory", MEMORY_SEEDS="3", MEMORY_STEPS="8192")
    trains = [c for c in calls if c[0] == "train"]
    assert [(c[c.index("--mode") + 1] if "--mode" in c else c[c.index("--method") + 1], "--memory" in c)
            for c in trains] == [("centralized", False), ("centralized", True), ("centralized-lstm", False),
                                 ("shared", False), ("shared", True)]
    assert all(c[c.index("--eval-freq") + 1] == "4096" for c in trains) and calls[-1][0] == "compare"


def test_an_unknown_probe_stops_the_script(sandbox):
    root, run = sandbox
    with pytest.raises(subprocess.CalledProcessError):
        run(OUT=str(root / "out"), PARTS="probes", PROBES="shared-f9")


def _agg(err_cm: float, force: float) -> dict:
    return {"rms_pos_err": {"iqm": err_cm / 100}, "mean_max_normal": {"iqm": force}}


def _results(task: str, method: str, err_cm: float, force: float, ood: bool = True) -> dict:
    agg = {"baseline": _agg(0.4, 7.0), "oracle": _agg(0.4, 5.0), method: _agg(err_cm, force)}
    res = {"env_config": {"task": task}, "aggregates": agg}
    if ood:
        res["ood"] = {"aggregates": {"baseline": _agg(0.5, 8.0), "oracle": _agg(0.4, 6.0),
                                     method: _agg(2 * err_cm, force)}}
    return res


def test_tradeoff_points_are_ratios_to_the_planner_and_the_oracle_per_task_and_split():
    pts = tradeoff_points([("a", _results("circle", "ppo-shared", 0.2, 5.5)),
                           ("b", _results("circle", "ppo-ctde", 0.8, 10.0, ood=False)),
                           ("c", _results("hold", "ppo-shared", 0.4, 5.0))])
    assert list(pts) == ["circle", "hold"]
    assert list(pts["circle"]) == ["baseline", "oracle", "a: ppo-shared", "b: ppo-ctde"]
    a = pts["circle"]["a: ppo-shared"]
    assert a["id"]["err_ratio"] == pytest.approx(0.5) and a["id"]["force_ratio"] == pytest.approx(1.1)
    assert a["ood"]["err_ratio"] == pytest.approx(0.8) and a["ood"]["force_ratio"] == pytest.approx(5.5 / 6)
    assert "ood" not in pts["circle"]["b: ppo-ctde"]
    assert pts["hold"]["c: ppo-shared"]["id"]["err_ratio"] == pytest.approx(1.0)


def test_tradeoff_plot_writes_the_png_and_refuses_bad_input(tmp_path):
    path = tmp_path / "t.png"
    pts = tradeoff_plot(path, [("a", _results("circle", "ppo-shared", 0.2, 5.5))])
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "a: ppo-shared" in pts["circle"]
    with pytest.raises(ValueError, match="force_tolerance"):
        tradeoff_plot(path, [("a", _results("circle", "ppo-shared", 0.2, 5.5))], force_tolerance=1.5)
    no_oracle = _results("circle", "ppo-shared", 0.2, 5.5)
    del no_oracle["aggregates"]["oracle"]
    with pytest.raises(ValueError, match="oracle"):
        tradeoff_points([("a", no_oracle)])
    with pytest.raises(ValueError, match="at least one"):
        tradeoff_points([])


def test_plot_script_labels_reports_and_prints_the_table(tmp_path, capsys):
    rep = tmp_path / "probe-x" / "report"
    rep.mkdir(parents=True)
    (rep / "results.json").write_text(json.dumps(_results("circle", "ppo-shared", 0.2, 5.5)))
    results_long_plot.main(["--out", str(tmp_path / "p.png"), str(rep), f"named={rep}"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[2] == "| `circle` | probe-x: ppo-shared | 0.50x | 1.10x | 0.80x | 0.92x |"
    assert lines[3].startswith("| `circle` | named: ppo-shared |")
    with pytest.raises(ValueError, match="results.json"):
        results_long_plot.read_reports([str(tmp_path)])


def test_plot_part_draws_the_reports_that_exist_and_fails_without_any(sandbox):
    root, run = sandbox
    shutil.copy(ROOT / "docs" / "results_long_plot.py", root / "docs" / "results_long_plot.py")
    out = root / "out"
    (root / "calls.log").touch()  # the plot part calls no coop-push
    with pytest.raises(subprocess.CalledProcessError):
        run(OUT=str(out), PARTS="plot")
    for rel, task in (("hold-pressure/report", "hold"), ("probes/shared-f0.5-mem/circle/report", "circle")):
        (out / rel).mkdir(parents=True)
        (out / rel / "results.json").write_text(json.dumps(_results(task, "m", 0.3, 6.0)))
    run(OUT=str(out), PARTS="plot")
    assert (root / "docs" / "results" / "long-tradeoff.png").read_bytes()[:4] == b"\x89PNG"


def test_tradeoff_points_keep_presets_of_one_task_apart():
    paper = _results("circle", "m", 0.2, 5.5)
    paper["env_config"]["preset"] = "paper"
    pressure = _results("circle", "m", 0.2, 5.5)
    pressure["env_config"]["preset"] = "pressure"
    pressure["aggregates"]["oracle"] = _agg(0.4, 6.0)
    pts = tradeoff_points([("a", paper), ("b", pressure)])
    assert list(pts) == ["circle/paper", "circle/pressure"]  # each against its own oracle
    assert pts["circle/paper"]["a: m"]["id"]["force_ratio"] == pytest.approx(1.1)
    assert pts["circle/pressure"]["b: m"]["id"]["force_ratio"] == pytest.approx(5.5 / 6)


def _episodes_csv(path, rows) -> None:
    with open(path, "w") as f:
        f.write("method,run,split,rms_pos_err,mean_max_normal,success\n")
        f.writelines(",".join(map(str, r)) + "\n" for r in rows)


def test_per_run_table_gives_each_runs_ratios_and_held_out_success(tmp_path, capsys):
    rep = tmp_path / "cell" / "report"
    rep.mkdir(parents=True)
    (rep / "results.json").write_text(json.dumps(_results("circle", "m", 0.2, 5.5)))
    rows = [("baseline", "baseline", "id", 0.004, 9.0, 1), ("oracle", "oracle", "id", 0.004, 5.0, 1)]
    rows += [("m", "/x/m-s0", "id", 0.002, 5.0, 1), ("m", "/x/m-s0", "ood", 0.009, 9.0, 0),
             ("m", "/x/m-s0", "ood", 0.001, 9.0, 1), ("m", "/x/m-s1", "id", 0.001, 6.0, 1),
             ("m", "/x/m-s1", "ood", 0.001, 9.0, 1)]
    _episodes_csv(rep / "episodes.csv", rows)
    lines = results_long_plot.per_run_table(str(rep)).splitlines()
    assert lines[2:] == ["| m | m-s0 | 0.50x | 1.00x | 0.50 |", "| m | m-s1 | 0.25x | 1.20x | 1.00 |"]
    results_long_plot.main(["--out", str(tmp_path / "p.png"), "--per-run", str(rep)])
    assert "| m | m-s1 | 0.25x | 1.20x | 1.00 |" in capsys.readouterr().out
    _episodes_csv(rep / "episodes.csv", rows[1:])
    with pytest.raises(ValueError, match="baseline"):
        results_long_plot.per_run_table(str(rep))
    with pytest.raises(ValueError, match="episodes.csv"):
        results_long_plot.per_run_table(str(tmp_path))
