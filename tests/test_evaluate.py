"""The evaluation protocol (train/evaluation/protocol.py) and its statistics (train/evaluation/statistics.py)."""

import json

import numpy as np
import pytest

from coop_env import CoopPushCore, make_config
from train.cli import main
from train.config.seeds import TRAIN_SEED_LIMIT, evaluation_seeds, validation_seeds
from train.evaluation.protocol import evaluate_policy_on_seeds
from train.evaluation.statistics import aggregate, iqm, probability_of_improvement, stratified_bootstrap

CFG = make_config(max_cycles=40)


class Constant:
    """Stand-in policy: the same normalised action for every finger."""

    def __init__(self, a=(-0.6, 0.0)):
        self.a = np.asarray(a, float)
        self.resets = 0

    def reset(self, env_ids=None):
        self.resets += 1

    def act_batch(self, obs, state):
        return np.broadcast_to(self.a, (obs.shape[0], obs.shape[1], 2)).copy()


def test_seed_lists_are_disjoint():
    test = set(evaluation_seeds(0, 1000)) | set(evaluation_seeds(3, 1000))
    val = set(validation_seeds(0, 100)) | set(validation_seeds(999_999, 100))
    assert len(test) == 2000 and not test & val
    assert min(test | val) >= TRAIN_SEED_LIMIT
    assert evaluation_seeds(0, 5) == evaluation_seeds(0, 8)[:5]
    with pytest.raises(ValueError, match="episodes"):
        evaluation_seeds(0, 0)


def test_evaluation_is_deterministic_and_batch_independent():
    seeds = evaluation_seeds(1, 4)
    a = evaluate_policy_on_seeds("baseline", CFG, seeds)["episodes"]
    b = evaluate_policy_on_seeds("baseline", CFG, seeds)["episodes"]
    assert a == b
    # an episode does not depend on the other episodes of the batch (up to float rounding of
    # batched linear algebra)
    c = evaluate_policy_on_seeds("baseline", CFG, seeds[2:3])["episodes"][0]
    assert c == {k: pytest.approx(v, rel=1e-9, abs=1e-12) for k, v in a[2].items()}


def test_metrics_match_a_hand_rollout():
    pol = Constant()
    s = evaluation_seeds(0, 2)
    res = evaluate_policy_on_seeds(pol, CFG, s)
    assert pol.resets == 1
    ep, tr = res["episodes"][1], res["traces"]
    # episode k is the episode of a single env reset with seed s_k
    core = CoopPushCore(1, config=CFG)
    core.reset(seed=s[1])
    pos, th, fmax, ret = [], [], [], 0.0
    for _ in range(CFG.max_cycles):
        _, r, te, tru, info = core.step(pol.act_batch(np.zeros((1, 3, 21)), None))
        pos.append(info["pos_err"][0])
        th.append(abs(info["theta_err"][0]))
        fmax.append(info["max_normal"][0])
        ret += r[0]
        if te[0] or tru[0]:
            break
    assert ep["length"] == len(pos)
    assert ep["rms_pos_err"] == pytest.approx(np.sqrt(np.mean(np.square(pos))))
    assert ep["rms_theta_err"] == pytest.approx(np.sqrt(np.mean(np.square(th))))
    assert ep["mean_max_normal"] == pytest.approx(np.mean(fmax))
    assert ep["peak_normal"] == pytest.approx(np.max(fmax))
    assert ep["final_pos_err"] == pytest.approx(pos[-1])
    assert ep["return"] == pytest.approx(ret)
    assert ep["success"] == float(pos[-1] < 0.01 and th[-1] < 0.05 and not ep["terminated"])
    assert tr["pos_err"].shape[1] == 2 and tr["normal_forces"].shape[1:] == (2, 3)
    np.testing.assert_allclose(tr["pos_err"][: len(pos), 1], pos)


def test_aggregate_iqm_and_interval():
    eps = [{m: float(v) for m in ("rms_pos_err", "rms_theta_err", "mean_max_normal",
                                  "peak_normal", "final_pos_err", "final_theta_err",
                                  "success", "return")} for v in range(1, 9)]
    agg = aggregate(eps, bootstrap=500)
    assert agg["return"]["mean"] == pytest.approx(4.5)
    assert agg["return"]["iqm"] == pytest.approx(np.mean([3, 4, 5, 6]))
    assert agg["return"]["ci_low"] <= agg["return"]["iqm"] <= agg["return"]["ci_high"]
    assert iqm(np.array([0, 1, 2, 3, 100.0])) < 10  # robust to the outlier


def test_stratified_bootstrap_and_probability_of_improvement():
    rng = np.random.default_rng(0)
    x = rng.normal(0.0, 1.0, (3, 20))
    p, lo, hi = stratified_bootstrap(x, n_boot=300)
    assert lo <= p <= hi
    better = x - 10.0  # lower is better for errors
    assert probability_of_improvement(better, x, higher_better=False, n_boot=100)[0] == 1.0
    assert probability_of_improvement(x, x, higher_better=False, n_boot=0)[0] == 0.5
    one = x[:1]
    assert probability_of_improvement(one, x, higher_better=True, n_boot=0)[0] == pytest.approx(
        np.mean([(np.sum(one[0, j] > x[:, j]) + 0.5 * np.sum(one[0, j] == x[:, j])) / 3
                 for j in range(20)]))


def test_cli_json_and_csv(tmp_path, capsys):
    csv = tmp_path / "eps.csv"
    rc = main(["evaluate", "--policy", "baseline", "pd-lp", "--episodes", "2", "--max-cycles",
               "30", "--json", "--csv", str(csv)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["results"]) == {"baseline", "pd-lp"}
    assert out["seeds"] == evaluation_seeds(0, 2)
    assert out["results"]["baseline"]["rms_pos_err"]["iqm"] > 0
    assert len(csv.read_text().splitlines()) == 1 + 4
    with pytest.raises(ValueError, match="policy"):
        evaluate_policy_on_seeds("no-such-policy", CFG, [1])


def test_policy_names_are_the_shortest_path_suffixes_that_tell_runs_apart(tmp_path):
    from train.commands.evaluate import policy_names

    a, b, c = (str(tmp_path / p) for p in ("runs/a/s0", "runs/b/s0", "runs/b/s1"))
    assert policy_names(["baseline", a, b, c]) == ["baseline", "a/s0", "b/s0", "s1"]
    assert policy_names(["baseline", str(tmp_path / "baseline")]) == ["baseline", f"{tmp_path.name}/baseline"]
    with pytest.raises(ValueError, match="given twice"):
        policy_names(["oracle", "oracle"])
