"""A sandbox for the docs/*.sh scripts' tests: a copy of the script in ``tmp/docs`` (the scripts
write below their parent folder) and a recording ``coop-push`` first on PATH."""
from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path


def script_sandbox(tmp_path: Path, script: Path, recorder: str) -> Callable[..., list[str]]:
    """``run(**env)``: runs the copy of ``script`` with ``env`` added and returns the lines the
    ``recorder`` (a bash script; ``$COOP_PUSH_LOG`` is its log) wrote so far."""
    (tmp_path / "docs").mkdir()
    shutil.copy(script, tmp_path / "docs" / script.name)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "coop-push").write_text(recorder)
    (bin_dir / "coop-push").chmod(0o755)
    log = tmp_path / "calls.log"
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}", "COOP_PUSH_LOG": str(log)}

    def run(**kw: str) -> list[str]:
        subprocess.run(["bash", str(tmp_path / "docs" / script.name)], env={**env, **kw}, check=True,
                       capture_output=True, timeout=60)
        return log.read_text().splitlines()
    return run
