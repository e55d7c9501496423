"""Classes selectable by name: the one registry helper of clients and policies.

A :class:`Registry` is a dict from a name to a class, filled by a class decorator
(:meth:`Registry.register`); a name is taken by one class only, and an unknown name is a
``ValueError`` that lists the known ones.
"""

from __future__ import annotations

from typing import Any, Generic, TypeVar

__all__ = ["Registry"]

C = TypeVar("C", bound=type)


class Registry(dict[str, C], Generic[C]):
    """Name -> class, keyed by each class's ``key`` attribute (``what`` names the kind in
    errors: ``"policy"``, ``"client"``)."""

    def __init__(self, what: str, key: str) -> None:
        super().__init__()
        self.what = what
        self.key = key

    def register(self, cls: C) -> C:
        """Class decorator: make ``cls`` selectable by its ``key`` attribute."""
        name = getattr(cls, self.key, "")
        if not name:
            raise ValueError(f"{cls.__name__} has no {self.key}")
        if self.get(name, cls) is not cls:
            raise ValueError(f"{self.what} {name!r} is taken by {self[name].__name__}")
        self[name] = cls
        return cls

    def lookup(self, name: str) -> C:
        """The class registered as ``name``; ``ValueError`` naming the known ones if none."""
        try:
            return self[name]
        except KeyError:
            raise ValueError(f"unknown {self.what} {name!r}; known: {', '.join(self)}") from None

    def make(self, name: str, *args: Any, **options: Any) -> Any:
        """An instance of the class registered as ``name``."""
        return self.lookup(name)(*args, **options)
