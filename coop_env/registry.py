"""The registries' shared machinery: one :class:`Registry` per kind (tasks, presets, and above this
package analytic policies and learned methods), its live name view :class:`Names`, the error of an
unknown name.

Reading a registry (iterating it, its length, ``name in registry``, looking up a name it lacks)
first loads the installed plugins (:func:`coop_env.plugins.load_plugins`), so an entry registered
by an installed package is there in every process; registering does not load them.
"""

from __future__ import annotations

from collections.abc import Iterator, MutableMapping, Sequence
from typing import Any, Generic, TypeVar

from .plugins import load_plugins

__all__ = ["Names", "Registry", "UnknownName"]

T = TypeVar("T")

#: what an unknown name's error adds: where the entries of another process come from
_SCRIPT_HINT = ("a {kind} registered in a script exists in that process only; an installed plugin "
                "(entry point group coop_push.plugins) reaches every command: docs/adding-a-task.md")


class UnknownName(KeyError, ValueError):
    """A name no entry of the registry has (a ``KeyError`` for mapping code, a ``ValueError`` for
    the configuration checks); the message lists the registered names."""

    def __str__(self) -> str:
        return str(self.args[0])


class Registry(MutableMapping, Generic[T]):
    """name -> entry (an instance of ``cls`` with a ``name``) of one ``kind``, in registration
    order. Reads load the plugins first (module docstring); :meth:`register` adds an entry."""

    def __init__(self, kind: str, cls: type):
        self.kind, self.cls = kind, cls
        self._entries: dict[str, T] = {}

    def register(self, entry: T, replace: bool = False) -> T:
        """Add ``entry``; a name registered already is a ``ValueError`` unless ``replace``."""
        if not isinstance(entry, self.cls):
            raise TypeError(f"register_{self.kind} takes a {self.cls.__name__}, got {type(entry).__name__}")
        name = entry.name  # type: ignore[attr-defined]
        if name in self._entries and not replace:
            raise ValueError(f"{self.kind} {name!r} is already registered (pass replace=True)")
        self._entries[name] = entry
        return entry

    def check(self, name: Any, what: str | None = None) -> str:
        """``name`` if registered, else ``ValueError`` naming ``what`` (default the kind) and the names."""
        if isinstance(name, str) and name in self:
            return name
        raise UnknownName(self._unknown(name, what))

    def _unknown(self, name: Any, what: str | None = None) -> str:
        hint = _SCRIPT_HINT.format(kind=self.kind)
        return f"{what or self.kind} must be one of {tuple(self._entries)}, got {name!r} ({hint})"

    def __getitem__(self, name: str) -> T:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            pass
        load_plugins()
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise UnknownName(self._unknown(name)) from None

    def __setitem__(self, name: str, entry: T) -> None:
        if getattr(entry, "name", None) != name:
            raise ValueError(f"{self.kind} registry: key {name!r} is not the entry's name")
        self.register(entry, replace=True)

    def __delitem__(self, name: str) -> None:
        del self._entries[name]

    def __iter__(self) -> Iterator[str]:
        load_plugins()
        return iter(tuple(self._entries))

    def __len__(self) -> int:
        load_plugins()
        return len(self._entries)

    def __contains__(self, name: object) -> bool:
        load_plugins()
        try:
            return name in self._entries
        except TypeError:  # unhashable
            return False

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self)})"


class Names(Sequence):
    """The names of a registry, in registration order (a live, read-only sequence of str)."""

    def __init__(self, registry: Registry | dict[str, Any]):
        self._reg = registry

    def __getitem__(self, i):  # type: ignore[override]
        return tuple(self._reg)[i]

    def __len__(self) -> int:
        return len(self._reg)

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._reg))

    def __contains__(self, name: object) -> bool:
        return name in self._reg

    def __repr__(self) -> str:
        return repr(tuple(self._reg))

    def __eq__(self, other: object) -> bool:
        return tuple(self) == (tuple(other) if isinstance(other, (tuple, list, Names)) else other)

    __hash__ = None  # type: ignore[assignment]
