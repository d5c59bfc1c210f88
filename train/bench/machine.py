"""Which machine a benchmark ran on: CPU model, its vector extensions, logical CPUs, the simulator's
(numba) threads and threading layer, torch's threads, versions and the load at the start.

A figure measured on one machine type does not hold on another (an AVX-512 Intel Xeon and an AVX2
AMD EPYC differ by more than their clock): every benchmark's table and JSON carry this.
"""

from __future__ import annotations

import os
import platform
import sys
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import llvmlite.binding as llvm
import numba
import numpy as np

import coop_env

__all__ = ["VECTOR_EXTENSIONS", "machine_info", "package_version", "describe"]

#: the SIMD extensions worth naming, widest first (x86 flags of /proc/cpuinfo; ARM's asimd/sve)
VECTOR_EXTENSIONS = ("avx512f", "avx512bw", "avx512vl", "avx512_vnni", "avx512_bf16", "avx2", "fma", "avx",
                     "sse4_2", "sve", "asimd")


def package_version(dist: str) -> str | None:
    """The installed version of distribution ``dist`` (``None`` if not installed)."""
    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def _cpuinfo() -> tuple[str | None, set[str]]:
    """CPU model name and flags from ``/proc/cpuinfo`` (Linux; ``(None, set())`` elsewhere)."""
    model, flags = None, set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and model is None:
                    model = value.strip()
                elif key in ("flags", "Features") and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    return model, flags


def _threading_layer() -> str | None:
    """numba's threading layer (``tbb``, ``omp`` or ``workqueue``), known once a parallel kernel ran."""
    try:
        return numba.threading_layer()
    except ValueError:
        return None


def machine_info() -> dict[str, Any]:
    """The machine and the process's thread settings, JSON-able. torch's threads are given when
    torch is loaded (this never imports it)."""
    model, flags = _cpuinfo()
    if not flags:  # no /proc/cpuinfo: what LLVM (numba's compiler) detects
        flags = {k.replace(".", "_") for k, on in llvm.get_host_cpu_features().items() if on}
    torch = sys.modules.get("torch")
    return {"cpus": os.cpu_count(), "cpu": model or platform.processor() or platform.machine(),
            "vector_extensions": [x for x in VECTOR_EXTENSIONS if x in flags],
            "llvm_cpu": llvm.get_host_cpu_name(),
            "numba_threads": numba.get_num_threads(), "numba_threading_layer": _threading_layer(),
            "torch_threads": torch.get_num_threads() if torch is not None else None,
            "python": platform.python_version(), "platform": platform.platform(), "numpy": np.__version__,
            "numba": numba.__version__, "coop_push": coop_env.__version__,
            "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}


def describe(m: dict[str, Any]) -> list[str]:
    """:func:`machine_info` as the lines of a benchmark table (missing entries of older results
    are left out)."""
    ext = " ".join(m.get("vector_extensions") or []) or "none named"
    llvm_cpu = f" (LLVM target {m['llvm_cpu']})" if m.get("llvm_cpu") else ""
    layer = f", {m['numba_threading_layer']} layer" if m.get("numba_threading_layer") else ""
    torch = m.get("torch_threads")
    load = m.get("load_average_1min")
    return [f"machine: {m.get('cpus')} logical CPUs, {m.get('cpu')}; vector extensions: {ext}{llvm_cpu}",
            f"threads: numba {m.get('numba_threads')}{layer}; torch "
            f"{torch if torch is not None else 'not loaded'}; python {m.get('python')}, numpy {m.get('numpy')}, "
            f"numba {m.get('numba')}; load average {'n/a' if load is None else f'{load:.2f}'} at start"]
