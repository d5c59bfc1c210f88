"""The marl-eval JSON layout written by ``coop-push compare`` (train/reports/marl_eval.py)."""

import json

import numpy as np
import pytest

from train.evaluation.protocol import METRICS
from train.reports.marl_eval import MARL_EVAL_METRICS, marl_eval_layout, marl_eval_runs


def _eps(n, v):
    return [{m: v + 0.01 * k for m in METRICS} for k in range(n)]


def _layout(log_rows=(3, 4)):
    learned = []
    for i, rows in enumerate(log_rows):
        log = {"env_steps": np.arange(1, rows + 1) * 100.0, "wall_clock_s": np.arange(rows) * 2.0,
               **{m: np.full(rows, 0.5 + i) for m in METRICS}}
        learned.append(("ppo-a" if i % 2 == 0 else "ppo-b", {"training": {"seed": i // 2,
                        "eval_episodes": 4}}, log, _eps(5, 1.0)))
    levels = []

    def level(name, key):
        levels.append((name, key))
        return {m: 2.0 for m in METRICS}

    runs = marl_eval_runs(learned, {"baseline": _eps(5, 3.0)}, level)
    return marl_eval_layout("circle-pressure", runs), levels


def check_marl_eval_schema(data):
    """What marl-eval's data_process_pipeline / create_matrices_for_rliable index: every algorithm
    of a task has the same runs and step keys, steps hold an int step_count and metric lists, the
    last key is absolute_metrics with the same metric names."""
    for tasks in data.values():
        for algos in tasks.values():
            ref_runs = ref_steps = None
            for runs in algos.values():
                assert ref_runs is None or sorted(runs) == ref_runs
                ref_runs = sorted(runs)
                for steps in runs.values():
                    keys = list(steps)
                    assert keys[-1] == "absolute_metrics"
                    assert ref_steps is None or keys == ref_steps
                    ref_steps = keys
                    names = set(steps["absolute_metrics"])
                    for k in keys[:-1]:
                        assert k.startswith("step_") and isinstance(steps[k]["step_count"], int)
                        assert {n for n in steps[k] if n not in ("step_count", "elapsed_time")} == names
                        assert all(isinstance(steps[k][n], list) for n in names)


def test_layout_is_rectangular_and_higher_is_better():
    data, levels = _layout()
    check_marl_eval_schema(json.loads(json.dumps(data)))
    algos = data["coop-push"]["circle-pressure"]
    assert set(algos) == {"ppo-a", "ppo-b", "baseline"}
    run = algos["ppo-b"]["seed_0"]
    assert list(run) == ["step_0", "step_1", "step_2", "absolute_metrics"]  # the fewest logs: 3
    assert run["step_2"]["step_count"] == 300
    neg, sign = MARL_EVAL_METRICS["rms_pos_err"]
    assert sign == -1 and run["absolute_metrics"][neg][0] == pytest.approx(-1.0)
    assert run["absolute_metrics"]["return"][0] == pytest.approx(1.0)
    assert algos["baseline"]["seed_0"]["step_1"][neg] == [-2.0]  # its validation level
    assert levels == [("baseline", (0, 4))]


def test_layout_loads_with_marl_eval():
    pipeline = pytest.importorskip("marl_eval.utils.data_processing_utils")
    data, _ = _layout()
    proc = pipeline.data_process_pipeline(json.loads(json.dumps(data)), ["return"])
    assert "extra" in proc
    mats, curves = pipeline.create_matrices_for_rliable(proc, "coop-push", ["return"])
    assert mats["mean_neg_rms_pos_err_m"]["ppo-a"].shape == (1, 1)
    assert curves["mean_norm_return"]["baseline"].shape == (1, 1, 3)


def test_method_name_tells_the_learner_action_and_force_weight():
    from train.config.methods import method_of

    def method_name(meta):  # a run's name in reports and marl-eval files: the method's one name
        return method_of(meta["training"]).label(meta["env_config"])

    meta = {"env_config": {}, "training": {"mode": "shared"}}
    assert method_name(meta) == "shared"
    assert method_name({**meta, "training": {"mode": "shared", "framework": "rllib"}}) == "rllib-shared"
    wrench = {"env_config": {"reward_weights": {"force": 1.0}},
              "training": {"mode": "centralized", "action": "wrench", "residual": True}}
    assert method_name(wrench) == "centralized-wrench-residual-f1"
