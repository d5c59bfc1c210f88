"""Name registries of tasks and presets: one dict per kind, its live name view, one register function."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any


class Names(Sequence):
    """The names of a registry, in registration order (a live, read-only sequence of str)."""

    def __init__(self, registry: dict[str, Any]):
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


def register(registry: dict[str, Any], entry: Any, cls: type, kind: str, replace: bool = False) -> Any:
    """Add ``entry`` (an instance of ``cls`` with a ``name``) to ``registry``; ``kind`` names it in errors."""
    if not isinstance(entry, cls):
        raise TypeError(f"register_{kind} takes a {cls.__name__}, got {type(entry).__name__}")
    if entry.name in registry and not replace:
        raise ValueError(f"{kind} {entry.name!r} is already registered (pass replace=True)")
    registry[entry.name] = entry
    return entry
