"""Named extension points: controllers, stages, scenario roles and the like register here under a name that
configs use. A lookup of an unknown name fails with one line naming the allowed ones."""

from __future__ import annotations

from typing import Callable, Generic, Iterator, TypeVar

from snakerl.config import ConfigError

T = TypeVar("T")


class Registry(Generic[T]):
    """name -> entry, filled by ``register`` (a decorator, or a call with the entry)."""

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T | None = None) -> Callable[[T], T] | T:
        def add(obj: T) -> T:
            if name in self._entries and self._entries[name] is not obj:
                raise ConfigError(f"{self.kind}={name!r} is invalid: registered already; allowed a new name")
            self._entries[name] = obj
            return obj

        return add if entry is None else add(entry)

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
