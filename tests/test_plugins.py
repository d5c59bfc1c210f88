"""Plugins (coop_env/plugins.py): a package written here and installed with pip, whose entry point
registers the recipes of docs/adding-a-task.md (a task, a preset, an analytic policy, a learned
method), reaches the commands that run in new processes (the ``coop-push`` commands and the
``--overlap`` worker a training starts); a failing plugin is named; ``import coop_env`` loads none.

The packages are installed into a folder of their own (``pip install --no-deps --target``) that only
the subprocesses see (``PYTHONPATH``), so this process's registries stay as they are."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from test_recipes import recipe_module

ROOT = Path(__file__).resolve().parents[1]


def _wheel(folder: Path, dist: str, module: str, source: str, entry_points: dict[str, str]) -> Path:
    """A pure-Python wheel of one module with ``coop_push.plugins`` entry points (no build backend
    needed: the files an installer reads, RECORD with their hashes)."""
    info = f"{dist.replace('-', '_')}-0.1.dist-info"
    files = {f"{module}.py": source,
             f"{info}/METADATA": f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n",
             f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: tests\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
             f"{info}/entry_points.txt": "[coop_push.plugins]\n"
                                         + "".join(f"{k} = {v}\n" for k, v in entry_points.items())}
    record = []
    for name, text in files.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(text.encode()).digest()).rstrip(b"=").decode()
        record.append(f"{name},sha256={digest},{len(text.encode())}")
    files[f"{info}/RECORD"] = "\n".join([*record, f"{info}/RECORD,,", ""])
    path = folder / f"{dist.replace('-', '_')}-0.1-py3-none-any.whl"
    with zipfile.ZipFile(path, "w") as z:
        for name, text in files.items():
            z.writestr(name, text)
    return path


def _install(wheel: Path, target: Path) -> Path:
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--quiet",
                    "--disable-pip-version-check", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, text=True, timeout=120)
    return target


def _env(site: Path, **extra: str) -> dict[str, str]:
    path = [str(site), *filter(None, [os.environ.get("PYTHONPATH")]), str(ROOT)]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path), **extra}


def _run(site: Path, cwd: Path, *args: str, code: str | None = None, timeout: int = 300,
         **extra: str) -> subprocess.CompletedProcess:
    """``coop-push ARGS`` (or ``python -c CODE``) in a new process that sees the packages in ``site``."""
    cmd = [sys.executable, "-c", code] if code is not None else [sys.executable, "-m", "train.cli", *args]
    return subprocess.run(cmd, cwd=cwd, env=_env(site, **extra), capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The recipes of docs/adding-a-task.md as the plugin package ``coop-push-ellipse``, installed."""
    tmp = tmp_path_factory.mktemp("plugin")
    source = recipe_module(tmp / "coop_push_ellipse.py").read_text()
    wheel = _wheel(tmp, "coop-push-ellipse", "coop_push_ellipse", source, {"ellipse": "coop_push_ellipse"})
    return _install(wheel, tmp / "site")


def test_installed_plugin_is_loaded_by_the_first_registry_read_not_by_the_import(site, tmp_path):
    code = ("import coop_env, coop_env.plugins as p; loaded = p._done; cfg = coop_env.make_config(task='ellipse'); "
            "from baselines.policy import POLICY_NAMES; from train.config.methods import METHODS; "
            "print(loaded, p.loaded_plugins(), 'slow-adaptation' in POLICY_NAMES, 'centralized-wide' in METHODS)")
    out = _run(site, tmp_path, code=code)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split("(")[0].strip() == "False"
    assert "('ellipse', 'coop_push_ellipse', 'coop-push-ellipse 0.1')" in out.stdout
    assert out.stdout.strip().endswith("True True")
    off = _run(site, tmp_path, code="from coop_env.trajectories import TASKS; print(list(TASKS))",
               COOP_PUSH_DISABLE_PLUGINS="1")
    assert off.returncode == 0 and "ellipse" not in off.stdout


def test_every_command_sees_the_plugin(site, tmp_path):
    check = _run(site, tmp_path, "check", "--task", "ellipse", "--preset", "slippery", "--cycles", "20")
    assert check.returncode == 0, check.stdout[-2000:] + check.stderr[-2000:]
    assert check.stdout.count("PASS") >= 5 and "FAIL" not in check.stdout

    ev = _run(site, tmp_path, "evaluate", "--policy", "slow-adaptation", "baseline", "--preset", "slippery",
              "--split", "ood", "--episodes", "2", "--max-cycles", "20", "--json")
    assert ev.returncode == 0, ev.stderr[-3000:]
    res = json.loads(ev.stdout)
    assert set(res["results"]) == {"slow-adaptation", "baseline"}

    # a training in a new process, whose --overlap worker is one more process
    tr = _run(site, tmp_path, "train", "--method", "centralized-wide", "--task", "ellipse", "--preset", "slippery",
              "--timesteps", "64", "--n-envs", "4", "--n-steps", "8", "--n-minibatches", "2", "--n-epochs", "1",
              "--max-cycles", "20", "--eval-freq", "0", "--overlap", "--no-progress", "--quiet")
    assert tr.returncode == 0, tr.stderr[-3000:]
    run = tmp_path / "runs" / "centralized-wide-ellipse-slippery-s0"
    meta = json.loads((run / "config.json").read_text())
    assert meta["env_config"]["task"] == "ellipse" and meta["env_config"]["preset"] == "slippery"
    assert meta["training"]["net_arch"] == [256, 256] and meta["training"]["overlap"] is True


def test_a_failing_plugin_is_named(tmp_path):
    source = "def register():\n    raise RuntimeError('no table here')\n"
    wheel = _wheel(tmp_path, "coop-push-broken", "coop_push_broken", source, {"broken": "coop_push_broken:register"})
    site = _install(wheel, tmp_path / "site")
    out = _run(site, tmp_path, "check", "--cycles", "5")
    assert out.returncode == 2
    assert ("coop-push plugin 'broken' (coop_push_broken:register, from coop-push-broken 0.1) failed: "
            "RuntimeError: no table here") in out.stderr
    assert "COOP_PUSH_DISABLE_PLUGINS=1" in out.stderr
    # every later read raises it again, and the package still imports
    code = ("import coop_env\nfrom coop_env.plugins import PluginError\nn = 0\nfor _ in range(2):\n"
            "    try:\n        coop_env.make_config()\n    except PluginError:\n        n += 1\nprint(n)")
    again = _run(site, tmp_path, code=code)
    assert again.returncode == 0 and again.stdout.strip() == "2", again.stderr[-2000:]
