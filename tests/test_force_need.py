"""train.evaluation.force_need: the least max normal force of the wrench the fingers applied, and
docs/force_need.py."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from baselines.coordination import minimax_distribution
from coop_env import make_config
from coop_env.geometry import grasp_matrix
from train.config.seeds import evaluation_seeds
from train.evaluation.force_need import force_need, moving_mean, needed_normal
from train.evaluation.protocol import evaluate_policy_on_seeds

CFG = make_config(task="circle", preset="pressure", max_cycles=40)
SPEC = importlib.util.spec_from_file_location("force_need_script", Path(__file__).resolve().parents[1] / "docs"
                                              / "force_need.py")


def test_the_planner_needs_all_of_its_force():
    """The planner distributes its wrench by the minimax LP itself: nothing of its force cancels."""
    eps = force_need("baseline", CFG, evaluation_seeds(0, 3))
    for e in eps:
        assert e["mean_needed_normal"] == pytest.approx(e["mean_max_normal"], rel=1e-9)
        assert abs(e["excess"]) < 1e-9
    ref = evaluate_policy_on_seeds("baseline", CFG, evaluation_seeds(0, 3), traces=False)["episodes"]
    assert [e["mean_max_normal"] for e in eps] == pytest.approx([e["mean_max_normal"] for e in ref])


def test_needed_force_is_at_most_the_force_used_and_a_squeeze_needs_none():
    """Any forces inside the cones are one way to apply their wrench, so the least max normal force
    of it is no larger; forces in the null space of G apply no wrench and need no force."""
    rng = np.random.default_rng(0)
    T, B, N = 5, 4, CFG.n_fingers
    fn = rng.uniform(0.5, 8.0, (T, B, N))
    ft = fn * CFG.mu_f * rng.uniform(-1, 1, (T, B, N))
    fn[-1, 0] = ft[-1, 0] = np.nan  # episode 0 ended: no step
    got = needed_normal({"normal_forces": fn, "tangential_forces": ft}, CFG)
    assert np.isnan(got[-1, 0]) and np.isfinite(got[:-1]).all()
    live = np.isfinite(fn).all(axis=-1)
    used = fn.max(axis=-1)[live]
    assert np.all(got[live] <= used + 1e-6) and np.any(got[live] < used - 0.1)
    # the world-frame wrench G(theta) F at any heading has the same least max normal force
    F = np.stack([fn, ft], axis=-1).reshape(T, B, 2 * N)[live]
    G = grasp_matrix(CFG.grasp.W, rng.uniform(-np.pi, np.pi, len(F)))
    world = minimax_distribution(G, np.einsum("kij,kj->ki", G, F), CFG.mu_f, CFG.f_max).max_normal
    np.testing.assert_allclose(got[live], world, rtol=1e-6, atol=1e-9)
    # the planner's own distribution of a wrench, plus an internal squeeze (a null-space force
    # inside the cones: the distribution of a zero wrench with its normals raised), needs what the
    # distribution alone needs
    G = grasp_matrix(CFG.grasp.W, np.zeros(1))
    base = minimax_distribution(G, np.array([[2.0, -1.0, 0.01]]), CFG.mu_f, CFG.f_max)
    null = np.linalg.svd(G[0])[2][3:]  # rows spanning the null space of G
    squeeze = null.T @ np.linalg.lstsq(null.T[0::2], np.ones(N), rcond=None)[0]  # normals all 1 N
    assert np.allclose(G[0] @ squeeze, 0.0, atol=1e-9)
    F = base.forces.reshape(1, 2 * N) + 3.0 * squeeze
    tr = {"normal_forces": F[None, :, 0::2], "tangential_forces": F[None, :, 1::2]}
    assert np.all(np.abs(F[0, 1::2]) <= CFG.mu_f * F[0, 0::2])  # inside the cones
    assert needed_normal(tr, CFG)[0, 0] == pytest.approx(base.max_normal[0], rel=1e-6)
    assert F[0, 0::2].max() > base.max_normal[0] + 1.0


def test_moving_mean_stays_inside_each_episode():
    x = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, np.nan], [3.0, np.nan], [4.0, np.nan]])
    got = moving_mean(x, 3)
    np.testing.assert_allclose(got[:, 0], [0.5, 1.0, 2.0, 3.0, 3.5])
    np.testing.assert_allclose(got[:2, 1], [1.0, 1.0])  # never averaged with the ended steps
    assert np.isnan(got[2:, 1]).all()
    np.testing.assert_array_equal(moving_mean(x, 1), x)
    with pytest.raises(ValueError, match="window"):
        moving_mean(x, 0)


def test_chattering_forces_need_more_than_their_mean_wrench():
    """The planner's forces change little from step to step: the need of its averaged wrench is its
    step need. A wrench alternating around a base every step needs more, step by step on average,
    than its mean (the base; the need is convex in the wrench), which the smoothed figure reports."""
    eps = force_need("baseline", CFG, evaluation_seeds(0, 2), window=3)
    for e in eps:
        assert e["mean_needed_smooth"] == pytest.approx(e["mean_needed_normal"], rel=0.01)
        assert 0.0 <= e["normal_rate"] < 0.5
    G = grasp_matrix(CFG.grasp.W, np.zeros(1))
    lp = [minimax_distribution(G, np.array([w]), CFG.mu_f, CFG.f_max) for w in
          ([2.0, -1.0, 0.01], [2.0, -1.0, 0.01 + 0.05], [2.0, -1.0, 0.01 - 0.05])]
    T = 10  # the offset wrench alternates around the base: mean wrench = base
    F = np.array([lp[1 + t % 2].forces.reshape(1, -1, 2) for t in range(T)])
    tr = {"normal_forces": F[..., 0], "tangential_forces": F[..., 1]}
    step = needed_normal(tr, CFG)[:, 0]
    smooth = needed_normal({k: moving_mean(v, 2) for k, v in tr.items()}, CFG)[1:, 0]
    np.testing.assert_allclose(smooth, lp[0].max_normal[0], rtol=1e-6)
    assert step.mean() > lp[0].max_normal[0] + 0.01  # the need is convex in the wrench


def test_script_prints_a_row_per_policy_and_refuses_bad_input(capsys):
    mod = importlib.util.module_from_spec(SPEC)
    SPEC.loader.exec_module(mod)
    assert mod.main(["--policy", "baseline", "pd-lp", "--episodes", "2", "--max-cycles", "30"]) == 0
    out = capsys.readouterr().out
    assert "| baseline |" in out and "| pd-lp |" in out and "share that cancels" in out
    assert "needed for its 5-step mean wrench" in out and "change per step" in out
    with pytest.raises(SystemExit):
        mod.main(["--policy", "baseline", "--window", "0"])
    assert mod.main(["--policy", "no-such-policy", "--episodes", "2"]) == 2
    assert "no-such-policy is not a run" in capsys.readouterr().err


def test_script_pools_the_runs_of_a_method(tmp_path, capsys):
    """Two runs of one method: a row per run, then one row for the method over both runs' episodes; a
    run trained with another force weight is evaluated too (no reward enters the figures)."""
    from train.cli import main as cli

    flags = ["--mode", "shared", "--task", "circle", "--preset", "pressure", "--max-cycles", "30",
             "--timesteps", "256", "--n-envs", "2", "--n-steps", "32", "--n-minibatches", "2", "--n-epochs",
             "1", "--eval-freq", "0", "--net-arch", "8,8", "--quiet"]
    for s in (0, 1):
        assert cli(["train", *flags, "--seed", str(s), "--out", str(tmp_path / f"s{s}")]) == 0
    assert cli(["train", *flags, "--force-weight", "0.5", "--out", str(tmp_path / "f")]) == 0
    capsys.readouterr()
    mod = importlib.util.module_from_spec(SPEC)
    SPEC.loader.exec_module(mod)
    runs = [str(tmp_path / n) for n in ("s0", "s1", "f")]
    assert mod.main(["--policy", *runs, "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "| s0 |" in out and "| s1 |" in out and "| f |" in out
    assert "| shared | 2 |" in out and "| shared-f0.5 | 1 |" in out
