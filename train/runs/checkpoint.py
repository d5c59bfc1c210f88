"""Whole, atomic checkpoints of a run directory (SB3 and RLlib runs alike).

A checkpoint is a set of files (model weights, normalisation statistics, ``config.json``) that
belong to the same training step. Replacing each file atomically, one after the other, is not
enough: a kill between two replacements leaves a model with another step's statistics. Here a
checkpoint is committed in three steps, each of which is atomic on a POSIX file system:

1. every file is written into a fresh staging directory ``checkpoints/.tmp-<id>/`` (fsynced),
   including a copy of the run's ``config.json`` that names the checkpoint;
2. the staging directory is renamed to ``checkpoints/<step>-<id>/`` (one ``rename``);
3. the run's top-level ``config.json`` is replaced (``os.replace``) by the new metadata, whose
   ``"checkpoint"`` entry points to that directory.

Only then are older checkpoint directories removed. Whatever the moment of a kill, the top-level
``config.json`` points to a complete checkpoint directory: the new one after step 3, the
previous one (not yet removed) before. :func:`latest` is what loaders use.

The files listed in ``top_level`` (SB3's ``model.zip``, ``normalization.npz``, ...) are
also hard-linked (copied where links are not supported) into the run directory itself, between
steps 2 and 3; these convenience copies are not read by our loaders. Run directories written
before this layout (no ``"checkpoint"`` entry) load from their top-level files.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["commit", "latest", "read_meta", "CHECKPOINTS", "is_run_dir", "install"]

#: the sub-directory of a run directory that holds the checkpoint directories
CHECKPOINTS = "checkpoints"
_TMP = ".tmp-"


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # platforms without directory handles (Windows)
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_tree(root: Path) -> None:
    for dirpath, _, files in os.walk(root):
        for f in files:
            _fsync_file(Path(dirpath) / f)
        _fsync_dir(Path(dirpath))


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(f"{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _link_or_copy(src: Path, dst: Path) -> None:
    """Atomically make ``dst`` a hard link to (or else a copy of) ``src``."""
    tmp = dst.with_name(f"{dst.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        os.link(src, tmp)
    except OSError:
        if src.is_dir():
            shutil.copytree(src, tmp)
        else:
            shutil.copy2(src, tmp)
    if dst.is_dir() and not dst.is_symlink():
        old = dst.with_name(f"{dst.name}.{uuid.uuid4().hex[:8]}.old")
        os.replace(dst, old)
        os.replace(tmp, dst)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, dst)


def commit(run_dir: str | Path, write: Callable[[Path], None], meta: dict[str, Any],
           step: int, top_level: tuple[str, ...] = ()) -> Path:
    """Write one whole checkpoint of ``run_dir``; returns its directory.

    ``write(staging_dir)`` writes the checkpoint's files into ``staging_dir``; ``meta`` is the
    run's ``config.json`` content (a copy with ``checkpoint``, ``checkpoint_step`` and
    ``saved_at`` added is written into the checkpoint and, last, to the top level); ``step`` is
    the training step the files belong to; ``top_level``: files of the checkpoint also linked
    into ``run_dir`` for convenience.
    """
    run_dir = Path(run_dir)
    root = run_dir / CHECKPOINTS
    root.mkdir(parents=True, exist_ok=True)
    cid = uuid.uuid4().hex[:10]
    staging = root / f"{_TMP}{cid}"
    staging.mkdir()
    name = f"{int(step):012d}-{cid}"
    meta = dict(meta)
    meta.update(checkpoint=f"{CHECKPOINTS}/{name}", checkpoint_step=int(step),
                saved_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    try:
        write(staging)
        with open(staging / "config.json", "w") as f:
            json.dump(meta, f, indent=2)
        _fsync_tree(staging)
        final = root / name
        os.rename(staging, final)  # step 2: the checkpoint exists as a whole
        _fsync_dir(root)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    for f in top_level:
        if (final / f).exists():
            _link_or_copy(final / f, run_dir / f)
    _write_json(run_dir / "config.json", meta)  # step 3: the run points to it
    _fsync_dir(run_dir)
    for old in root.iterdir():  # older checkpoints and leftovers of killed writes
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return final


def read_meta(run_dir: str | Path) -> dict[str, Any]:
    """The run's top-level ``config.json`` (plain JSON); ``ValueError`` if there is none."""
    p = Path(run_dir) / "config.json"
    if not p.is_file():
        raise ValueError(f"{run_dir} is not a training run directory (expected a config.json "
                         "written by coop-push train or coop-push rllib)")
    with open(p) as f:
        return json.load(f)


def latest(run_dir: str | Path) -> tuple[dict[str, Any], Path]:
    """``(config.json contents, directory holding the checkpoint's files)`` of the last complete
    checkpoint of ``run_dir`` (the run directory itself for the older flat layout)."""
    run_dir = Path(run_dir)
    meta = read_meta(run_dir)
    rel = meta.get("checkpoint")
    if not rel:
        return meta, run_dir
    d = run_dir / rel
    if not (d / "config.json").is_file():
        raise ValueError(f"{run_dir}: config.json names checkpoint {rel!r}, which is missing")
    return meta, d


def is_run_dir(path: str | Path) -> bool:
    """Whether ``path`` holds a run (a ``config.json`` with ``env_config`` and ``training``)."""
    try:
        meta = read_meta(path)
    except (ValueError, json.JSONDecodeError, OSError):
        return False
    return isinstance(meta, dict) and "env_config" in meta and "training" in meta


def install(src_checkpoint: str | Path, run_dir: str | Path, top_level: tuple[str, ...] = ()) -> Path:
    """Make the checkpoint directory ``src_checkpoint`` (e.g. a copy restored by Ray Tune on
    another node) the run's current checkpoint, committed like :func:`commit`."""
    src = Path(src_checkpoint)
    with open(src / "config.json") as f:
        meta = json.load(f)

    def write(d: Path) -> None:
        for p in src.iterdir():
            if p.name == "config.json":
                continue
            (shutil.copytree if p.is_dir() else shutil.copy2)(p, d / p.name)

    return commit(run_dir, write, meta, int(meta.get("checkpoint_step", meta.get("timesteps_done", 0))),
                  top_level=top_level)
