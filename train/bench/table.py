"""``coop-push bench``'s table: the machine, our figures, the peers, the scaling, the ratios and the
targets of a :func:`train.bench.suite.run_benchmarks` result."""

from __future__ import annotations

from typing import Any

from train.bench import peers as peer_table
from train.bench.machine import describe
from train.bench.timing import format_rate

__all__ = ["format_table"]


def format_table(res: dict[str, Any]) -> str:
    """Human-readable report of :func:`train.bench.suite.run_benchmarks`' result, the machine first."""
    s = res["settings"]
    B = s["batch"]
    lines = [f"coop-push bench  (B={B}, {s['seconds']} s per figure, best of {s['chunks']} chunks)",
             *describe(res["machine"]), ""]
    o, p = res["ours"], res["peers"]

    def row(name: str, d: dict[str, Any] | None, unit: str, key: str | None = None) -> None:
        if d is None:
            err = res["errors"].get(key or name, "")
            lines.append(f"  {name:<34} {'n/a':>10}   {err}")
        else:
            lines.append(f"  {name:<34} {format_rate(d['per_s']):>10} {unit:<14} "
                         f"({d['ms_per_call']:.3f} ms/call)")

    lines.append("ours")
    row("parallel_env step (3 agents)", o.get("parallel_env"), "steps/s", "parallel_env")
    row(f"core.step B={B} (+resets)", o.get("core"), "env-steps/s", "core")
    row(f"core.step B={B} (step calls only)", o.get("core_step_only"), "env-steps/s", "core")
    row(f"vector env B={B}", o.get("vector_env"), "env-steps/s", "vector_env")
    row(f"baseline policy + core B={B}", o.get("baseline"), "env-steps/s", "baseline")
    c = o.get("coordination")
    if c is None:
        lines.append(f"  {'coordination':<34} {'n/a':>10}   {res['errors'].get('coordination', '')}")
    else:
        for k, v in c.items():
            if isinstance(v, float) and (k.endswith("_per_s") or k.startswith("ratio")):
                unit = "decisions/s" if k.endswith("_per_s") else "x"
                lines.append(f"  {'coordination ' + k:<34} {format_rate(v):>10} {unit}")
    mem = o.get("memory")
    if mem is not None:
        lines.append(f"  {'memory: arrays per env':<34} {mem['array_bytes_per_env']:>10.0f} bytes")
        lines.append(f"  {'memory: tracemalloc per env':<34} "
                     f"{mem['tracemalloc_bytes_per_env']:>10.0f} bytes")
        lines.append(f"  {'memory: step transients per env':<34} "
                     f"{mem['step_transient_bytes_per_env']:>10.0f} bytes")
    if p:
        lines += ["", "peers"]
        for peer in peer_table.PEERS:
            if peer.key not in p:
                continue
            f = p[peer.key]
            row(peer.label(f, B), f, peer.unit, peer.key)
            if f is not None and peer.detail is not None:
                lines.append(f"    {peer.detail(f)}")
    sc = o.get("scaling")
    if sc:
        lines += ["", "scaling (core.step calls of the loop with resets)",
                  f"  {'what':<22} {'cells':>6} {'fingers':>8} {'B':>6} {'ms/step':>10} "
                  f"{'us/env-step':>12} {'env-steps/s':>12}"]
        for kind, key in (("quadrature", "quadrature"), ("fingers", "fingers"),
                          ("batch", "batch_size")):
            for r in sc[kind]:
                lines.append(f"  {kind + '=' + str(r[key]):<22} {r['cells']:>6} {r['fingers']:>8} "
                             f"{r['batch']:>6} {r['ms_per_call']:>10.3f} "
                             f"{1e6 / r['per_s']:>12.3f} {format_rate(r['per_s']):>12}")
    if res["ratios"]:
        lines += ["", "ratios (ours / peer)"]
        lines += [f"  {k:<34} {'n/a' if v is None else format(v, '.3g'):>10}"
                  for k, v in res["ratios"].items()]
    lines += ["", "targets"]
    for t in res["targets"].values():
        mark = "n/a" if t["met"] is None else ("MET" if t["met"] else "not met")
        val = "n/a" if t["value"] is None else f"{t['value']:.3g}"
        lines.append(f"  {t['what']:<62} {val:>9} (>= {t['target']:g}) {mark}")
    if res["errors"]:
        lines += ["", "not measured"]
        lines += [f"  {k}: {v}" for k, v in res["errors"].items()]
    lines.append(f"\n(wall time {res['wall_seconds']:.1f} s)")
    return "\n".join(lines)
