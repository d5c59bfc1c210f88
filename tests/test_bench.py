"""``coop-push bench`` (train/bench/): the quick run gives well-formed figures; peers optional; the
machine it ran on is in the table and the JSON."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
import time

import gymnasium
import pytest

import coop_env  # noqa: F401 - registers CoopPush-v0
from train.bench import machine, ours, peers, profile, suite, table, timing
from train.cli import main


def _finite_positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def _run_json(capsys, *extra: str) -> dict:
    assert main(["bench", "--quick", "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def _has(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


@pytest.fixture(scope="module")
def quick() -> dict:
    """One ``coop-push bench --quick --json`` run (a real process: stdout must be pure JSON even
    when C solvers print banners) shared by the tests of ours."""
    proc = subprocess.run([sys.executable, "-m", "train.cli", "bench", "--quick", "--json"],
                          capture_output=True, text=True, timeout=600)  # a fresh clone compiles the kernels first
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def test_quick_json_ours_figures(quick):
    ours = quick["ours"]
    assert quick["settings"]["quick"] is True and quick["settings"]["peers"] is False
    assert quick["peers"] == {} and "parallel_env_vs_mpe2" not in quick["ratios"]
    for name in ("core", "core_step_only"):
        f = ours[name]
        assert _finite_positive(f["per_s"]) and _finite_positive(f["ms_per_call"]), name
        # env-steps/s = B / seconds per call
        assert f["per_s"] == pytest.approx(f["batch"] * 1e3 / f["ms_per_call"], rel=1e-9)
        assert f["batch"] == 256 and f["fingers"] == 3 and f["calls"] >= 2 * timing.CHUNKS
    # the step calls alone are faster than the loop with its resets, measured over the same calls
    assert ours["core_step_only"]["per_s"] > ours["core"]["median_per_s"]
    assert 0.0 < ours["core"]["reset_share"] < 1.0
    optional = {"parallel_env": _has("coop_env.parallel"),
                "vector_env": "CoopPush-v0" in gymnasium.registry,
                "baseline": _has("baselines.policy"),
                "coordination": _has("baselines.coordination")}
    for name, available in optional.items():
        if available:
            assert ours[name] is not None, quick["errors"].get(name)
    if ours["parallel_env"] is not None:
        assert _finite_positive(ours["parallel_env"]["per_s"])
        assert ours["parallel_env"]["agents"] == 3
    if ours["baseline"] is not None:
        assert _finite_positive(ours["baseline"]["per_s"])
    if ours["vector_env"] is not None:
        assert _finite_positive(ours["vector_env"]["per_s"])
    if ours["coordination"] is not None:
        nums = [v for v in ours["coordination"].values() if isinstance(v, float)]
        assert nums and all(math.isfinite(v) for v in nums)
    for name, msg in quick["errors"].items():
        assert ours.get(name) is None and msg, name


def test_table_and_json_say_which_machine(quick):
    """CPU model, vector extensions, logical CPUs, numba's threads and threading layer, torch's
    threads: in the JSON, and in the table's first lines."""
    m = quick["machine"]
    assert m["cpus"] >= 1 and m["cpu"] and m["numba_threads"] >= 1
    assert m["numba_threading_layer"] in ("tbb", "omp", "workqueue")  # known once a parallel kernel ran
    assert set(m["vector_extensions"]) <= set(machine.VECTOR_EXTENSIONS)
    try:
        flags = next(line for line in open("/proc/cpuinfo") if line.startswith("flags")).split()
    except (OSError, StopIteration):
        flags = None
    if flags is not None:  # what the CPU reports, in the benchmark's words
        assert [x for x in machine.VECTOR_EXTENSIONS if x in flags] == m["vector_extensions"]
    assert m["torch_threads"] is None  # the simulator's benchmarks run without torch in the process
    head = "\n".join(table.format_table(quick).splitlines()[:3])
    for text in (f"{m['cpus']} logical CPUs", m["cpu"], *m["vector_extensions"],
                 f"numba {m['numba_threads']}, {m['numba_threading_layer']} layer", "torch not loaded"):
        assert text in head, text
    with_torch = table.format_table({**quick, "machine": {**m, "torch_threads": 2}})
    assert "torch 2;" in with_torch


def test_quick_memory_and_scaling(quick):
    mem = quick["ours"]["memory"]
    cells = quick["ours"]["core"]["cells"]
    # at least the hidden cell weights (K float64) and the state (q, v) of every environment
    assert mem["array_bytes_per_env"] >= 8 * (cells + 6)
    assert _finite_positive(mem["tracemalloc_bytes_per_env"])
    assert mem["tracemalloc_bytes_per_env"] >= 8 * cells
    sc = quick["ours"]["scaling"]
    assert [r["quadrature"] for r in sc["quadrature"]] == list(ours.QUADRATURES)
    assert [r["cells"] for r in sc["quadrature"]] == [3 * q * q for q in ours.QUADRATURES]
    assert [r["fingers"] for r in sc["fingers"]] == list(ours.FINGERS)
    assert [r["batch_size"] for r in sc["batch"]] == [1, 64]
    for kind in sc.values():
        for r in kind:
            assert _finite_positive(r["per_s"]) and _finite_positive(r["ms_per_call"])
    assert all(r["substeps"] == 5 for r in sc["batch"])  # control_dt / physics_dt by default


def _no_coordination(monkeypatch) -> None:
    """The coordination figure (cvxpy compile included) is covered by the quick run; skip it."""
    monkeypatch.setattr(ours, "bench_coordination", lambda n, seed=0, quick=False: {
        "fast_batched_per_s": 1.0, "cvxpy_per_s": 1.0})


def test_table_output_and_bad_arguments(capsys, monkeypatch):
    _no_coordination(monkeypatch)
    assert main(["bench", "--quick", "--seconds", "0.03", "--batch", "64"]) == 0
    out = capsys.readouterr().out
    for text in ("ours", "core.step B=64", "scaling", "targets", "quadrature=12"):
        assert text in out
    assert main(["bench", "--quick", "--batch", "0"]) == 2
    assert "--batch" in capsys.readouterr().err
    assert main(["bench", "--quick", "--seconds", "-1"]) == 2
    with pytest.raises(ValueError, match="batch"):
        suite.run_benchmarks(batch=0)
    with pytest.raises(ValueError, match="seconds"):
        suite.run_benchmarks(seconds=float("nan"))


def test_time_rate_counts_calls():
    r = timing.time_rate(lambda: time.sleep(0.01), 0.09, warmup=1)
    # sleep only ever lasts longer: at most 100 calls/s, and the loop overhead is tiny
    assert 20 < r["calls_per_s"] <= 101 and r["calls"] >= 2 * timing.CHUNKS
    assert r["median_calls_per_s"] <= r["calls_per_s"] and r["seconds"] >= 0.09


def test_finger_contacts_scaling_configs():
    for n in ours.FINGERS:
        cfg, _closure = ours._config_for_fingers(n)
        assert cfg.n_fingers == n
    assert ours._config_for_fingers(2)[1] is False  # two pushing fingers are never force-closure
    assert ours._config_for_fingers(3)[1] is True
    with pytest.raises(ValueError, match="fingers"):
        ours.finger_contacts(5)


def test_ratios_and_targets_from_figures(monkeypatch):
    """The driver's ratios are ours / peer and targets compare against the TARGETS thresholds."""
    def fig(per_s, **kw):
        return {"per_s": per_s, "median_per_s": per_s, "ms_per_call": 1.0, "calls": 6, **kw}

    monkeypatch.setattr(ours, "bench_parallel_env", lambda s, seed=0: fig(40_000.0))
    monkeypatch.setattr(ours, "bench_core", lambda B, s, seed=0, **k: fig(2e6, step_only=fig(3e6)))
    monkeypatch.setattr(ours, "bench_vector_env", lambda B, s, seed=0: fig(5e5))
    monkeypatch.setattr(ours, "bench_baseline", lambda B, s, seed=0: fig(30_000.0))
    monkeypatch.setattr(ours, "bench_coordination", lambda n, seed=0, quick=False: {
        "fast_batched_per_s": 1e6, "fast_single_per_s": 2e4, "cvxpy_per_s": 200.0})
    monkeypatch.setattr(ours, "bench_memory", lambda *a, **k: {})
    monkeypatch.setattr(ours, "bench_scaling", lambda *a, **k: {})
    monkeypatch.setattr(peers, "bench_mpe2", lambda s, seed=0: fig(4_000.0))
    monkeypatch.setattr(peers, "bench_vmas", lambda B, s, seed=0: fig(1e6))
    res = suite.run_benchmarks(batch=64, seconds=0.01, peers=True)
    assert res["ratios"]["parallel_env_vs_mpe2"] == pytest.approx(10.0)
    assert res["ratios"]["core_vs_vmas"] == pytest.approx(2.0)
    assert res["ratios"]["core_step_only_vs_vmas"] == pytest.approx(3.0)
    assert res["ratios"]["vector_env_vs_vmas"] == pytest.approx(0.5)
    assert res["ratios"]["coordination_vs_cvxpy"] == pytest.approx(5000.0)
    t = res["targets"]
    assert t["parallel_env_vs_mpe2"]["met"] is True and t["vector_env_vs_vmas"]["met"] is False
    assert t["baseline_env_steps_per_s"]["value"] == 30_000.0
    assert t["coordination_batched_per_s"]["value"] == 1e6 and t["coordination_batched_per_s"]["met"]
    json.dumps(res)  # JSON-able


def test_missing_peers_are_reported_and_ours_still_measured(monkeypatch, capsys):
    _no_coordination(monkeypatch)
    monkeypatch.setitem(sys.modules, "mpe2", None)  # import mpe2 -> ImportError
    monkeypatch.setitem(sys.modules, "vmas", None)
    res = _run_json(capsys, "--peers", "--seconds", "0.02", "--batch", "64")
    for peer in ("mpe2_simple_spread", "vmas_transport"):
        assert res["peers"][peer] is None
        assert "pip install -e .[bench]" in res["errors"][peer]
    assert _finite_positive(res["ours"]["core"]["per_s"])
    assert res["ratios"]["core_vs_vmas"] is None and res["targets"]["core_vs_vmas"]["met"] is None


def test_peers_measured_when_installed(capsys, monkeypatch):
    pytest.importorskip("mpe2")
    pytest.importorskip("vmas")
    _no_coordination(monkeypatch)
    res = _run_json(capsys, "--peers", "--seconds", "0.05", "--batch", "64")
    mpe, vm = res["peers"]["mpe2_simple_spread"], res["peers"]["vmas_transport"]
    assert mpe is not None and vm is not None, res["errors"]
    assert _finite_positive(mpe["per_s"]) and mpe["agents"] == 3
    assert mpe["scenario"] == peers.mpe2_simple_spread()[0] and mpe["version"]  # named in the JSON
    assert _finite_positive(vm["per_s"]) and vm["batch"] == 64
    by_threads = vm["per_s_by_torch_threads"]  # the ratio is against VMAS' better thread setting
    assert "1" in by_threads and vm["per_s"] == pytest.approx(max(by_threads.values()))
    assert res["ratios"]["core_vs_vmas"] == pytest.approx(
        res["ours"]["core"]["per_s"] / vm["per_s"])
    if res["ours"]["parallel_env"] is not None:
        assert _finite_positive(res["ratios"]["parallel_env_vs_mpe2"])


def test_profile_report_names_the_hot_paths():
    rep = profile.profile_report(batch=64, steps=1, top=5)
    for text in ("parallel_env.step", "core.step B=64", "core.reset of 4 of 64 envs", "tottime"):
        assert text in rep
    assert "task_kernels.py" in rep  # the fused numba step kernel shows up in the step profiles


def test_mpe2_scenario_follows_the_installed_release(monkeypatch):
    """mpe2 1.2 has ``simple_spread_v4`` only, 1.1 ``simple_spread_v3`` only: the newest is used,
    and the table names the release and the scenario."""
    import types

    v3, v4 = types.ModuleType("mpe2.simple_spread_v3"), types.ModuleType("mpe2.simple_spread_v4")
    for name in [m for m in sys.modules if m == "mpe2" or m.startswith("mpe2.")]:  # a real mpe2 imported before
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "mpe2", types.ModuleType("mpe2"))  # not a package: submodules absent
    monkeypatch.setitem(sys.modules, "mpe2.simple_spread_v3", v3)
    assert peers.mpe2_simple_spread() == ("simple_spread_v3", v3)
    monkeypatch.setitem(sys.modules, "mpe2.simple_spread_v4", v4)
    assert peers.mpe2_simple_spread() == ("simple_spread_v4", v4)
    monkeypatch.delitem(sys.modules, "mpe2.simple_spread_v3")
    monkeypatch.delitem(sys.modules, "mpe2.simple_spread_v4")
    with pytest.raises(ImportError, match="simple_spread_v4"):
        peers.mpe2_simple_spread()
    res = {"machine": {"cpus": 2, "cpu": "x", "python": "3", "numpy": "2", "numba": "0", "numba_threads": 2,
                       "load_average_1min": 0.0},
           "settings": {"batch": 64, "seconds": 0.1, "chunks": 3}, "ours": {}, "ratios": {}, "targets": {},
           "errors": {}, "wall_seconds": 1.0,
           "peers": {"mpe2_simple_spread": {"per_s": 4000.0, "ms_per_call": 0.25, "version": "1.2.0",
                                            "scenario": "simple_spread_v4"}}}
    assert "mpe2 1.2.0 simple_spread_v4 (N=3)" in table.format_table(res)
