"""docs/libraries.sh: the trainings and the comparison it issues (a recording `coop-push`, which also
stands in for `python -m benchmarl.run` through $PYTHON)."""
import subprocess
from pathlib import Path

from script_sandbox import script_sandbox

SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "libraries.sh"
RECORDER = '#!/usr/bin/env bash\necho "$PWD $*" >> "$COOP_PUSH_LOG"\n'


def test_script_parses():
    assert subprocess.run(["bash", "-n", str(SCRIPT)]).returncode == 0


def test_every_learner_at_one_budget_then_one_comparison(tmp_path):
    run = script_sandbox(tmp_path, SCRIPT, RECORDER)
    out = tmp_path / "out"
    calls = run(OUT=str(out), SEEDS="4", BUDGET="8192", PYTHON="coop-push")
    assert [c.split()[1] for c in calls] == ["train", "train", "rllib", "-m", "-m", "compare"]
    for c in calls[:3]:
        assert "--task circle --preset pressure --timesteps 8192 --seed 4" in c
    assert "--mode shared" in calls[0] and "--mode ctde" in calls[1] and "--mode shared" in calls[2]
    for c, alg in zip(calls[3:5], ("coop_mappo", "coop_ippo"), strict=True):
        d = out / f"benchmarl-{alg}-s4"
        assert c.split()[0] == str(d) and f"algorithm={alg} task=coop_push/circle experiment=coop_push" in c
        assert "seed=4" in c and "experiment.max_n_frames=8192" in c and f"experiment.save_folder={d}" in c
    compare = calls[5].split()
    assert compare[2:7] == [str(out / n) for n in ("sb3-shared-s4", "sb3-ctde-s4", "rllib-shared-s4",
                                                   "benchmarl-coop_mappo-s4", "benchmarl-coop_ippo-s4")]
    assert "--analytic oracle --episodes 32" in calls[5] and f"--out {out / 'report'}" in calls[5]
    log = (out / "times.log").read_text()
    assert "start sb3-shared-s4" in log and "end benchmarl-coop_ippo-s4" in log and "end compare" in log
    # run again: the finished trainings are not repeated, the comparison is
    again = run(OUT=str(out), SEEDS="4", BUDGET="8192", PYTHON="coop-push")[len(calls):]
    assert [c.split()[1] for c in again] == ["compare"]
