"""docs/bench_pairs.py: the paired table of interleaved bench runs."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SPEC = importlib.util.spec_from_file_location("bench_pairs", Path(__file__).parents[1] / "docs" / "bench_pairs.py")
bench_pairs = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(bench_pairs)


def _run(core: float, vmas: float) -> dict:
    figure = {"per_s": core}
    return {"ours": {"parallel_env": figure, "core": figure, "core_step_only": figure, "vector_env": figure},
            "peers": {"vmas_transport": {"per_s": vmas}, "mpe2_simple_spread": {"per_s": 2000.0}},
            "ratios": {"core_vs_vmas": core / vmas, "core_step_only_vs_vmas": core / vmas,
                       "vector_env_vs_vmas": core / vmas, "parallel_env_vs_mpe2": core / 2000.0}}


def test_pairs_the_ith_runs_and_reports_median_and_range() -> None:
    before = [_run(400e3, 400e3), _run(500e3, 500e3), _run(300e3, 300e3)]
    after = [_run(800e3, 400e3), _run(600e3, 500e3), _run(900e3, 300e3)]
    row = next(line for line in bench_pairs.table(before, after).splitlines() if line.startswith("| core / VMAS"))
    assert row == "| core / VMAS | 1.00 [1.00, 1.00] | 2.00 [1.20, 3.00] | 2.00 [1.20, 3.00] |"


def test_unequal_numbers_of_runs_are_refused() -> None:
    with pytest.raises(ValueError, match="as many runs"):
        bench_pairs.table([_run(1.0, 1.0)], [])
