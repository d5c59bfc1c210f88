"""Plugins: tasks, presets, analytic policies and learned methods registered by an installed package.

A registration in a script (``register_task(...)`` and the like) exists in that Python process only;
``coop-push train`` and the processes the commands start (the ``coop-push train`` subprocesses of
``coop-push pareto``, Ray trials and env runners, the ``--overlap`` worker, BenchMARL's command line)
import the package afresh and never see it. A *plugin* reaches every process: an installed
distribution that declares an entry point in the group :data:`GROUP` (``coop_push.plugins``)::

    # pyproject.toml of the plugin package
    [project.entry-points."coop_push.plugins"]
    ellipse = "my_package.coop_push_plugin"            # a module, imported for its register_* calls
    slow = "my_package.coop_push_plugin:register_all"  # or a callable, called once without arguments

When: once per process, lazily, the first time any registry is read (iterated, counted, asked
whether it holds a name, or asked for a name it lacks): ``TASKS``/``TASK_REGISTRY``,
``PRESETS``/``PRESET_REGISTRY``, ``baselines.policy.POLICY_NAMES``, ``train.config.methods.METHODS``.
``import coop_env`` itself loads nothing, and neither does a read while a module of coop-push
(``coop_env``, ``baselines``, ``train``) is being imported (a table built at import time sees the
entries registered so far), so a plugin never meets a half-imported module. Entry points load in
the order of their names; a plugin may read the registries while it loads (it sees what is
registered so far).

Errors: an entry point that fails to import, call or register raises :class:`PluginError` naming the
entry point, its distribution and the cause, on that read and on every later one (the plugins that
did load stay registered). ``COOP_PUSH_DISABLE_PLUGINS=1`` in the environment skips every plugin.
"""

from __future__ import annotations

import os
import sys
import threading
import types
from typing import Any

__all__ = ["GROUP", "DISABLE_ENV", "PluginError", "load_plugins", "loaded_plugins"]

#: the entry-point group a plugin distribution declares
GROUP = "coop_push.plugins"
#: set to 1 (or true/yes) to load no plugin
DISABLE_ENV = "COOP_PUSH_DISABLE_PLUGINS"
#: the packages whose import defers loading (module docstring)
_PACKAGES = ("coop_env", "baselines", "train")


class PluginError(RuntimeError):
    """A plugin (entry point of :data:`GROUP`) failed to load; the message names it and the cause."""


_lock = threading.RLock()
_done = False
_loading = False
_error: PluginError | None = None
_loaded: list[tuple[str, str, str]] = []


def _disabled() -> bool:
    return os.environ.get(DISABLE_ENV, "").strip().lower() in ("1", "true", "yes")


def _importing_ours() -> bool:
    """Whether a module of :data:`_PACKAGES` is being imported right now."""
    for name, module in list(sys.modules.items()):
        if name.partition(".")[0] in _PACKAGES and getattr(getattr(module, "__spec__", None), "_initializing", False):
            return True
    return False


def _entry_points() -> list[Any]:
    """The entry points of :data:`GROUP`, once each (a distribution seen twice on ``sys.path``
    lists them twice), sorted by name."""
    from importlib.metadata import entry_points  # only when a registry is first read

    unique = {(ep.name, ep.value): ep for ep in entry_points(group=GROUP)}
    return [unique[k] for k in sorted(unique)]


def _distribution(ep: Any) -> str:
    dist = getattr(ep, "dist", None)
    return f"{dist.name} {dist.version}" if dist is not None else "unknown distribution"


def _load(ep: Any) -> None:
    """Import the entry point's module (its ``register_*`` calls register) and call it if it names
    a callable."""
    obj = ep.load()
    if not isinstance(obj, types.ModuleType):
        if not callable(obj):
            raise TypeError(f"{ep.value} is neither a module nor a callable (got {type(obj).__name__})")
        obj()


def load_plugins() -> None:
    """Load every plugin once (see the module docstring); later calls return at once, or raise the
    :class:`PluginError` of the first load again."""
    global _done, _loading, _error
    if _done:
        if _error is not None:
            raise _error
        return
    with _lock:
        if _done or _loading:  # loaded meanwhile, or read by a plugin while it loads
            if _error is not None:
                raise _error
            return
        if _importing_ours():  # later, on the first read after the import
            return
        _loading = True
        failures: list[str] = []
        first: Exception | None = None
        try:
            for ep in () if _disabled() else _entry_points():
                try:
                    _load(ep)
                except Exception as exc:  # noqa: BLE001 - reported below, naming the plugin
                    first = first or exc
                    failures.append(f"coop-push plugin {ep.name!r} ({ep.value}, from {_distribution(ep)}) "
                                    f"failed: {type(exc).__name__}: {exc}")
                else:
                    _loaded.append((ep.name, ep.value, _distribution(ep)))
        finally:
            _loading = False
            _done = True
        if failures:
            _error = PluginError("; ".join(failures) + f" (set {DISABLE_ENV}=1 to run without plugins)")
            raise _error from first


def loaded_plugins() -> tuple[tuple[str, str, str], ...]:
    """``(name, value, distribution)`` of each plugin loaded in this process (loading them first)."""
    load_plugins()
    return tuple(_loaded)
