"""Named extension points: controllers, stages, scenario roles and the like register here under a name that
configs use. A lookup of an unknown name fails with one line naming the allowed ones."""

from __future__ import annotations

from typing import Callable, Generic, Iterator, TypeVar

from snakerl.config import ConfigError

T = TypeVar("T")


class Registry(Generic[T]):
    """name -> entry, filled by ``register`` (a decorator, or a call with the entry), or by ``lookup`` from an
    importable ``_target_`` outside the package (an entry of ``entry_type``, or a function returning one)."""

    def __init__(self, kind: str, entry_type: type | None = None):
        self.kind = kind
        self.entry_type = entry_type
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T | None = None) -> Callable[[T], T] | T:
        def add(obj: T) -> T:
            if name in self._entries and self._entries[name] is not obj:
                raise ConfigError(f"{self.kind}={name!r} is invalid: registered already; allowed a new name")
            self._entries[name] = obj
            return obj

        return add if entry is None else add(entry)

    def lookup(self, name: str, target: str | None, field: str) -> T:
        """The entry ``name``; a ``target`` not yet registered is imported (``field`` names it in errors) first."""
        if target and name not in self._entries:
            self.register(name, self._resolve(target, field))
        return self[name]

    def _resolve(self, target: str, field: str) -> T:
        from hydra.utils import get_object

        kind = self.entry_type.__name__
        try:
            obj = get_object(target)
            entry = obj if isinstance(obj, self.entry_type) else obj()
        except Exception as err:  # an import error, a missing name or a failing factory: the user's module
            reason = (str(err).strip().splitlines() or [""])[0].rstrip(":")
            raise ConfigError(f"{field}={target!r} is invalid ({type(err).__name__}: {reason}); allowed an importable "
                              f"path to a {kind} or a function returning one") from None
        if not isinstance(entry, self.entry_type):
            raise ConfigError(f"{field}={target!r} is invalid: it gave a {type(entry).__name__}; allowed a {kind} or a "
                              "function returning one")
        return entry

    def __getitem__(self, name: str) -> T:
        if name not in self._entries:
            raise ConfigError(f"{self.kind}={name!r} is invalid: allowed {'|'.join(self._entries)}")
        return self._entries[name]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def items(self):
        return self._entries.items()
