"""`coop-push demo --budget tiny` end to end, and `coop-push compare` on its runs."""

import json

from train.cli import main


def test_demo_tiny_writes_report(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--budget", "tiny", "--timesteps", "512", "--episodes", "2",
               "--max-cycles", "60", "--out", str(out), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert f"report: {out / 'report.md'}" in text
    rows = {line.split()[0] for line in text.splitlines() if line.strip()}
    # every method under its one name (train.config.methods), the same as its run directory's
    assert {"baseline", "pd-lp", "qp", "oracle", "centralized", "shared", "shared-residual"} <= rows
    md = (out / "report.md").read_text()
    assert "| method | runs |" in md and "| shared-residual | 1 |" in md
    assert "Probability of improvement" in md
    for png in ("learning_curves.png", "tracking.png", "forces.png", "metrics.png"):
        assert (out / png).stat().st_size > 1000
        assert f"]({png})" in md
    res = json.loads((out / "results.json").read_text())
    assert res["seeds"] and set(res["aggregates"]) >= {"baseline", "centralized"}
    # compare on the demo's runs, as a user would
    runs = sorted(str(p) for p in (out / "runs").iterdir())
    rc = main(["compare", *runs, "--baseline", "baseline", "--episodes", "2",
               "--bootstrap", "50", "--out", str(tmp_path / "cmp")])
    assert rc == 0
    assert "| shared | 1 |" in (tmp_path / "cmp" / "report.md").read_text()
