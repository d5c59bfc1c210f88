"""``coop-push reproduce`` (baselines.reproduce): periods, summary and figures (quick run)."""

import json

from baselines.reproduce import reproduction_period
from train.cli import main


def test_reproduction_periods_are_stable_with_margin():
    # the longest candidate period keeping the 6 dB gain margin (docs/design.md, erratum 8)
    assert [reproduction_period(r) for r in (0.3, 0.1, 0.05)] == [0.005, 0.0005, 0.0002]


def test_reproduce_quick_writes_summary_and_figures(tmp_path):
    out = tmp_path / "repro"
    assert main(["reproduce", "--out", str(out), "--seconds", "0.2", "--rho", "0.3", "0.1"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["errata"]["P_matches_printed_4dp"]
    matches = [m["matches"] for m in s["errata"]["printed_eigenvalue_matches"]]
    assert sum(matches) == 4 and not any(matches[2:4])  # the misprinted pair (erratum 6)
    assert s["errata"]["printed_neuron_constant_in_q2"]
    assert set(s["runs"]) == {"0.3", "0.1"}
    assert set(s["law_checks"]) == {"adaptation_sign_plus", "adaptation_sign_minus",
                                    "f_max_30_protected", "f_max_30_unprotected"}
    for run in s["runs"].values():
        m = run["metrics"]
        for key in ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal",
                    "final_pos_err", "final_theta_err", "success"):
            assert key in m
        assert m["coordination"]["solves"] == run["steps"] > 0
        assert run["sampled_spectral_radius"] < 1.0
        for name in run["figures"].values():
            assert (out / name).stat().st_size > 10_000
