"""BenchMARL experiment folders as runs (train/runs/benchmarl.py, train/learners/benchmarl/): read
beside an SB3 run, evaluated and compared on the same seeds, their curves read; what is not a run is
refused with the path and what was expected. The BenchMARL tests skip without benchmarl."""

from __future__ import annotations

import csv
import json
import math
import shutil
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest

from coop_env import CoopPushCore, make_config
from train.learners.frameworks import LEARNERS, load_policy
from train.runs.run_dir import config_diff, read_run

needs_benchmarl = pytest.mark.skipif(find_spec("benchmarl") is None, reason="needs benchmarl")
CFG = dict(task="circle", preset="pressure", max_cycles=50)
#: the recipe's MAPPO for 4 iterations of 200 frames (4 envs x 50 steps): evaluations after
#: iterations 0, 1 and 3 (frames 200, 400, 800), checkpoints at 400 and 800 frames
TINY = dict(max_n_frames=800, on_policy_collected_frames_per_batch=200, on_policy_n_envs_per_worker=4,
            on_policy_n_minibatch_iters=1, on_policy_minibatch_size=100, evaluation_interval=400,
            evaluation_episodes=2, checkpoint_interval=400, checkpoint_at_end=True, render=False,
            create_json=False)


def _files(folder: Path) -> dict[str, float]:
    return {str(p.relative_to(folder)): p.stat().st_mtime for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A tiny BenchMARL experiment (seed 3, in its save folder) and a tiny SB3 run (seed 1)."""
    from coop_env import benchmarl_task as bt
    from train.config.settings import TrainConfig
    from train.learners.sb3.training import train

    root = tmp_path_factory.mktemp("runs")
    (root / "bm").mkdir()
    exp = bt.make_experiment("coop_mappo", "circle", seed=3, task_config={"max_cycles": 50},
                             save_folder=str(root / "bm"), **TINY)
    exp.run()
    sb3 = root / "sb3"
    train(make_config(**CFG), TrainConfig(mode="shared", seed=1, timesteps=512, n_envs=2, n_steps=64,
                                          n_minibatches=2, n_epochs=1, eval_freq=256, eval_episodes=2,
                                          checkpoint_freq=256, net_arch=[16, 16]), sb3, progress_bar=False, verbose=0)
    return {"exp": exp, "save": root / "bm", "folder": Path(exp.folder_name), "sb3": sb3, "root": root}


@needs_benchmarl
def test_an_experiment_folder_reads_as_a_run(runs):
    folder = runs["folder"]
    for path in (runs["save"], folder):  # the save folder with one experiment, or the experiment
        run = read_run(path)
        assert run.path == folder and run.framework == "benchmarl"
        assert run.label == run.method.name == "benchmarl-coop_mappo" and run.method.command is None
        assert run.checkpoint == folder / "checkpoints" / "checkpoint_800.pt"
    assert run.meta["timesteps_done"] == 800 and not run.meta["interrupted"]
    s = run.settings
    assert (s.mode, s.seed, s.timesteps, s.eval_episodes) == ("coop_mappo", 3, 800, 2)
    assert s.algorithm_config["normalize_advantage"] is True  # the recipe's config, read from config.pkl
    # the task's env config is what coop-push train writes for the same flags
    assert config_diff(run.meta["env_config"], read_run(runs["sb3"]).meta["env_config"]) == []
    assert config_diff(run.env_config.to_dict(), make_config(**CFG).to_dict()) == []
    with open(folder / folder.name / "scalars" / "timers_total_time.csv") as f:
        total = [float(r[1]) for r in csv.reader(f)]
    assert run.meta["wall_clock_s"] == pytest.approx(total[-1]) and total[-1] > 0
    from train.runs.logs import read_eval_log

    rows = read_eval_log(folder)
    assert [r["env_steps"] for r in rows] == [200, 400, 800] and [r["iteration"] for r in rows] == [0, 1, 3]
    assert all(0 < r["rms_pos_err"] < 0.5 and math.isfinite(r["return"]) and 0 <= r["success"] <= 1 for r in rows)
    with open(folder / folder.name / "scalars" / "eval_info_mean_max_normal.csv") as f:
        assert [r["mean_max_normal"] for r in rows] == pytest.approx([float(r[1]) for r in csv.reader(f)])


@needs_benchmarl
def test_the_loaded_policy_is_the_last_checkpoints_and_refuses_another_config(runs):
    from coop_env import benchmarl_task as bt

    folder = runs["folder"]
    before = _files(folder)
    policy = load_policy(runs["save"])
    core = CoopPushCore(4, **CFG)
    obs = core.reset(seed=5)
    act = policy.act_batch(obs, core.state())
    np.testing.assert_allclose(act, bt.BenchMARLPolicy(runs["exp"]).act_batch(obs, core.state()), rtol=1e-6)
    assert config_diff(policy.config.to_dict(), make_config(**CFG).to_dict()) == []
    with pytest.raises(ValueError, match=r"differing keys \['max_cycles'\]"):
        load_policy(folder, make_config(**{**CFG, "max_cycles": 60}))
    assert _files(folder) == before  # loading writes nothing into the experiment folder
    with pytest.raises(ValueError, match="trained by BenchMARL"):
        LEARNERS["benchmarl"].train(make_config(), None, runs["root"] / "x")


@needs_benchmarl
def test_compare_reads_benchmarl_beside_sb3_on_the_same_seeds(runs, tmp_path, capsys):
    from train.cli import main
    from train.reports.compare import compare

    res = compare([runs["sb3"], runs["save"]], tmp_path, episodes=3, n_boot=20, verbose=False)
    assert res["n_runs"] == {"baseline": 1, "shared": 1, "benchmarl-coop_mappo": 1}
    assert [(r["method"], r["seed"], r["timesteps_done"]) for r in res["runs"]] == [
        ("shared", 1, 512), ("benchmarl-coop_mappo", 3, 800)]
    with open(tmp_path / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    seeds = {m: [int(r["seed"]) for r in rows if r["method"] == m] for m in res["n_runs"]}
    assert len(seeds["baseline"]) == 3 and seeds["benchmarl-coop_mappo"] == seeds["shared"] == seeds["baseline"]
    with open(tmp_path / "marl_eval.json") as f:
        algos = json.load(f)["coop-push"]["circle-pressure"]
    bm = algos["benchmarl-coop_mappo"]["seed_3"]
    assert len(bm["absolute_metrics"]["neg_rms_pos_err_m"]) == 3
    assert bm["step_0"]["step_count"] == 200  # its first evaluation, from BenchMARL's csv logs
    assert (tmp_path / "learning_curves.png").is_file()
    # coop-push evaluate on the folder: the run's own env config
    capsys.readouterr()
    assert main(["evaluate", "--policy", str(runs["folder"]), "--episodes", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env_config"]["max_cycles"] == 50 and len(out["episodes"]) == 2
    assert {e["policy"] for e in out["episodes"]} == {runs["folder"].name}


@needs_benchmarl
def test_a_save_folder_with_two_experiments_or_no_checkpoint_is_refused(runs, tmp_path):
    two = tmp_path / "two"
    for name in ("a", "b"):
        (two / name).mkdir(parents=True)
        shutil.copy(runs["folder"] / "config.pkl", two / name / "config.pkl")
    with pytest.raises(ValueError, match="holds 2 BenchMARL experiment folders"):
        read_run(two)
    with pytest.raises(ValueError, match="without checkpoints"):
        read_run(two / "a")


def test_a_folder_that_is_no_run_is_refused_naming_what_was_expected(tmp_path):
    (tmp_path / "empty").mkdir()
    for p in (tmp_path / "empty", tmp_path / "missing"):
        with pytest.raises(ValueError, match=rf"{p.name} is not a run: expected a run directory .* or a "
                                             "BenchMARL experiment folder"):
            read_run(p)


@pytest.mark.skipif(find_spec("benchmarl") is not None, reason="benchmarl installed")
def test_without_benchmarl_an_experiment_folder_asks_for_it(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "checkpoint_10.pt").write_bytes(b"")
    (tmp_path / "config.pkl").write_bytes(b"")
    with pytest.raises(ValueError, match="reading it needs benchmarl"):
        read_run(tmp_path)


@needs_benchmarl
def test_the_recipe_script_reads_the_folder_as_compare_does(runs, tmp_path, capsys):
    """docs/benchmarl_recipe.py: the last checkpoint, its evaluation beside the planner, the curves of
    read_benchmarl_eval_log; a folder that is no experiment is refused naming the argument."""
    import importlib.util

    from train.runs.benchmarl import read_benchmarl_eval_log

    spec = importlib.util.spec_from_file_location("benchmarl_recipe",
                                                  Path(__file__).parents[1] / "docs" / "benchmarl_recipe.py")
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    out = tmp_path / "r.json"
    plot = tmp_path / "c.png"
    assert recipe.main([str(runs["save"]), "--episodes", "2", "--json", str(out), "--plot", str(plot)]) == 0
    result = json.loads(out.read_text())
    (row,) = result["runs"]
    assert (row["algorithm"], row["seed"], row["frames"]) == ("coop_mappo", 3, 800)
    log = read_benchmarl_eval_log(runs["folder"])
    hit = [r["env_steps"] for r in log if r["rms_pos_err"] <= 0.01]
    assert row["frames_to_1cm"] == (int(hit[0]) if hit else None)
    assert result["env_config"]["max_cycles"] == 50 and len(result["seeds"]) == 2
    assert plot.stat().st_size > 0 and "planner (baseline)" in capsys.readouterr().out
    with pytest.raises(ValueError, match="run_dir must be a BenchMARL experiment folder"):
        recipe.main([str(tmp_path)])
