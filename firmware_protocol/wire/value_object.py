"""The base of every message: equality by value over numpy fields, and the decoder's trusted constructor."""

from __future__ import annotations

from typing import TypeVar

import numpy as np

__all__ = ["ValueObject", "trusted", "store"]

_Message = TypeVar("_Message", bound="ValueObject")


def trusted(cls: type[_Message], *values: object) -> _Message:
    """Build a message from values the decoder has already checked and normalised."""
    message = object.__new__(cls)
    for name, value in zip(cls.__slots__, values):
        object.__setattr__(message, name, value)
    return message


def store(message: ValueObject, **values: object) -> None:
    """Store a constructor's checked values on its frozen message."""
    for name, value in values.items():
        object.__setattr__(message, name, value)


class ValueObject:
    """Equality and hashing by value for slotted dataclasses whose fields may be numpy arrays."""

    __slots__: tuple[str, ...] = ()

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        for name in self.__slots__:
            mine, theirs = getattr(self, name), getattr(other, name)
            if isinstance(mine, np.ndarray):
                if not np.array_equal(mine, theirs):
                    return False
            elif mine != theirs:
                return False
        return True

    def __hash__(self) -> int:
        return hash(tuple(
            (v.dtype.str, v.tobytes()) if isinstance(v, np.ndarray) else v
            for v in (getattr(self, name) for name in self.__slots__)
        ))
