"""docs/results.sh: the commands it issues (a recording `coop-push` on PATH) and the names it uses."""
import re
import subprocess
from pathlib import Path

import pytest
from script_sandbox import script_sandbox

from coop_env.presets import PRESETS
from coop_env.trajectories import TASKS
from train.config.methods import METHODS

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "results.sh"


def script_methods() -> list[str]:
    """The learned methods of the script's sweeps (its ``METHODS=(...)`` line)."""
    return re.search(r"^METHODS=\(([^)]*)\)", SCRIPT.read_text(), re.M).group(1).split()

# records its argv; a `pareto` call writes the plot the script copies, a `sweep` the report plots
RECORDER = """#!/usr/bin/env bash
echo "$*" >> "$COOP_PUSH_LOG"
if [ "$1" = pareto ]; then
  while [ $# -gt 0 ]; do [ "$1" = --out ] && mkdir -p "$2" && echo png > "$2/pareto.png"; shift; done
fi
if [ "$1" = sweep ]; then
  out=""; preset=""
  while [ $# -gt 0 ]; do
    case "$1" in --out) out=$2;; --presets) preset=$2;; esac; shift
  done
  if [ -n "$out" ]; then mkdir -p "$out/report-$preset"; echo png > "$out/report-$preset/metrics.png"
    echo '{}' > "$out/sweep.json"; fi
fi
"""


@pytest.fixture
def sandbox(tmp_path):
    """A copy of the script in tmp_path/docs (it writes below its parent folder) and the recorder."""
    return tmp_path, script_sandbox(tmp_path, SCRIPT, RECORDER)


def test_script_parses():
    assert subprocess.run(["bash", "-n", str(SCRIPT)]).returncode == 0


def test_names_in_the_script_exist():
    text = SCRIPT.read_text()
    methods = script_methods()
    pareto = re.search(r"coop-push pareto .*?--methods ([^\\]*)\\", text, re.S).group(1).split()
    assert methods and pareto
    assert set(methods + pareto) <= set(METHODS)
    for name, pool in (("TASKS", TASKS), ("PRESETS", PRESETS)):
        default = re.search(rf"\${{{name}:-([^}}]*)}}", text).group(1).split()
        assert default and set(default) <= set(pool), name


def test_one_sweep_per_cell_then_no_pareto(sandbox):
    root, run = sandbox
    calls = run(OUT=str(root / "out"), TASKS="circle hold", PRESETS="paper", SEEDS="0 1", PARETO="0")
    assert [c.split()[0] for c in calls] == ["sweep", "sweep"]
    for call, task in zip(calls, ("circle", "hold"), strict=True):
        assert f"--out {root / 'out'}/{task}-paper " in call
        assert "--timesteps 500000" in call and "--presets paper --seeds 0 1" in call
        assert f"--env-args --task {task}" in call and "--split both" in call
        assert "--methods " + " ".join(script_methods()) in call
    assert (root / "docs" / "results" / "circle-paper-metrics.png").exists()
    log = (root / "out" / "times.log").read_text()
    assert "start sweep circle paper" in log and "end sweep hold paper" in log and "pareto" not in log


def test_resume_and_pareto(sandbox):
    root, run = sandbox
    out = str(root / "out")
    run(OUT=out, TASKS="circle", PRESETS="hard", SEEDS="3", PARETO="0")
    calls = run(OUT=out, TASKS="circle", PRESETS="hard", SEEDS="3", PARETO_SEEDS="0", RESUME="1",
                TIMESTEPS="2048")[1:]
    assert calls[0] == f"sweep --resume {out}/circle-hard --quiet"
    assert calls[1].startswith("pareto --presets pressure paper") and "--timesteps 2048" in calls[1]
    assert "--seeds 0 " in calls[1]
    assert [c.split()[0] for c in calls[2:]] == ["compare", "compare"]
    assert (root / "docs" / "results" / "pareto.png").read_text() == "png\n"
