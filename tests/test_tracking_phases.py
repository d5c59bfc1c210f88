"""baselines.hinf.critically_damped_gains and docs/tracking_phases.py: the error and force of a
policy split into the transient and the rest, and the analytic planners with fast gains."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from baselines.hinf import critically_damped_gains, error_dynamics
from coop_env import make_config
from train.config.seeds import evaluation_seeds
from train.evaluation.protocol import evaluate_policy_on_seeds

CFG = make_config(task="circle", preset="pressure", max_cycles=120)
SPEC = importlib.util.spec_from_file_location("tracking_phases_script",
                                              Path(__file__).resolve().parents[1] / "docs" / "tracking_phases.py")
script = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(script)


@pytest.mark.parametrize("w", [0.5, 10, 30.0])
def test_critically_damped_gains_put_a_double_pole_at_minus_w(w):
    A, _ = error_dynamics(*critically_damped_gains(w))
    np.testing.assert_allclose(np.linalg.eigvals(A).real, -w, rtol=1e-6)


@pytest.mark.parametrize("bad", [0, -3.0, float("nan"), float("inf"), True, "30"])
def test_critically_damped_gains_refuse_a_bad_bandwidth(bad):
    with pytest.raises(ValueError, match="bandwidth"):
        critically_damped_gains(bad)


def test_phases_split_the_episode_at_the_transient():
    """The transient and the rest partition each episode's steps: their mean squares, weighted by
    their step counts, give the whole episode's rms error and mean force."""
    res = evaluate_policy_on_seeds("baseline", CFG, evaluation_seeds(0, 3))
    steps, T = 40, CFG.max_cycles
    m = script.phase_metrics(res, steps)
    whole = np.sqrt((steps * m["err_transient"] ** 2 + (T - steps) * m["err_after"] ** 2) / T)
    np.testing.assert_allclose(whole, m["rms_pos_err"], rtol=1e-6)
    np.testing.assert_allclose((steps * m["force_transient"] + (T - steps) * m["force_after"]) / T,
                               m["mean_max_normal"], rtol=1e-6)
    assert np.all(m["err_transient"] > m["err_after"])  # the error decays from its initial offset


def test_fast_gains_make_the_oracle_converge_faster_at_its_force():
    """With the true friction and 30 rad/s gains the oracle removes the initial error within the
    first second, where the paper's gains leave most of it, at about the same force."""
    seeds = evaluation_seeds(0, 3)
    paper = script.phase_metrics(evaluate_policy_on_seeds("oracle", CFG, seeds), 100)
    fast = script.phase_metrics(evaluate_policy_on_seeds(script.fast_gains_policy("oracle", 30.0, 5.0), CFG,
                                                         seeds), 100)
    assert np.all(fast["rms_pos_err"] < 0.6 * paper["rms_pos_err"])
    assert np.all(fast["err_after"] < 0.1 * paper["err_after"])
    np.testing.assert_allclose(fast["mean_max_normal"], paper["mean_max_normal"], rtol=0.1)


def test_script_prints_the_table_and_refuses_bad_arguments(capsys):
    assert script.main(["--policy", "oracle", "--bandwidth", "20", "--episodes", "2", "--max-cycles", "60",
                        "--transient", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "| oracle, 20 rad/s |" in out and "t < 0.3 s" in out and "| baseline | 1.00 |" in out
    for argv, word in ((["--bandwidth", "-1"], "bandwidth"), (["--transient", "0"], "transient"),
                       (["--rho", "nan"], "rho")):
        assert script.main(["--policy", "oracle", "--episodes", "2", *argv]) == 2
        assert word in capsys.readouterr().err
