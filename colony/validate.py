"""The checks of what users pass in: one for each kind of value, shared by every constructor and command.

Each returns the value in its plain Python type or raises :class:`~colony.errors.ConfigError`
with a message naming the setting, the value and what is allowed (``robots = 0: allowed is an
integer >= 1``). Integers may be numpy integers; a bool is never taken for a number.
:func:`command_line` turns a check into an argparse type.
"""

from __future__ import annotations

import argparse
import enum
import math
import operator
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from colony.errors import ConfigError

__all__ = ["integer", "real", "choice", "flag", "id_list", "command_line"]

T = TypeVar("T")


def _bounds(low: float | None, high: float | None, *, above: float | None = None, below: float | None = None) -> str:
    parts = []
    if low is not None and high is not None:
        return f"from {low:g} to {high:g}"
    if low is not None:
        parts.append(f">= {low:g}")
    if above is not None:
        parts.append(f"> {above:g}")
    if high is not None:
        parts.append(f"<= {high:g}")
    if below is not None:
        parts.append(f"< {below:g}")
    return " and ".join(parts)


def _refuse(name: str, value: Any, allowed: str) -> ConfigError:
    error = ConfigError(f"{name} = {value!r}: allowed is {allowed}")
    error.allowed = allowed  # type: ignore[attr-defined]  # what command_line() says instead
    return error


def integer(value: Any, name: str, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int within ``[low, high]`` (either bound may be left open)."""
    allowed = f"an integer {_bounds(low, high)}".rstrip()
    if isinstance(value, bool):
        raise _refuse(name, value, allowed)
    try:
        number = operator.index(value)
    except TypeError:
        raise _refuse(name, value, allowed) from None
    if (low is not None and number < low) or (high is not None and number > high):
        raise _refuse(name, value, allowed)
    return number


def real(value: Any, name: str, *, low: float | None = None, high: float | None = None, above: float | None = None,
         below: float | None = None) -> float:
    """``value`` as a finite float within the bounds: ``low``/``high`` inclusive, ``above``/``below`` exclusive."""
    allowed = f"a finite number {_bounds(low, high, above=above, below=below)}".rstrip()
    if isinstance(value, bool) or isinstance(value, str):
        raise _refuse(name, value, allowed)
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise _refuse(name, value, allowed) from None
    if not math.isfinite(number) or (low is not None and number < low) or (high is not None and number > high) \
            or (above is not None and number <= above) or (below is not None and number >= below):
        raise _refuse(name, value, allowed)
    return number


def choice(value: Any, name: str, allowed: Iterable[T]) -> T:
    """``value`` if it is one of ``allowed`` (an enum's member by its value too: ``"maze"`` for ``WorldName.MAZE``)."""
    options = list(allowed)
    for option in options:
        if value == option or (isinstance(option, enum.Enum) and value == option.value):
            return option
    listed = ", ".join(repr(o.value if isinstance(o, enum.Enum) else o) for o in options)
    raise _refuse(name, value, f"one of {listed}")


def flag(value: Any, name: str) -> bool:
    """``value`` if it is ``True`` or ``False`` (numpy's bools too)."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return bool(value)
    raise _refuse(name, value, "true or false")


def id_list(text: Any, name: str, *, low: int, high: int | None = None, merge: bool = False,
            example: str = "1-8 or 1,2,5") -> tuple[int, ...]:
    """``"1-3,5"`` (or an int, or a list of ints) as ids in ``[low, high]``.

    Each part is checked before a range is expanded. With ``merge``, ids are returned sorted
    and once each; without, in the order given and a repeated id is refused.
    """
    allowed = f"ids like {example}, each an integer {_bounds(low, high)}"
    if isinstance(text, bool):
        raise _refuse(name, text, allowed)
    parts: list[tuple[int, int]] = []
    if isinstance(text, (list, tuple)) or not isinstance(text, str):
        items = list(text) if isinstance(text, (list, tuple)) else [text]
        for item in items:
            one = integer(item, name, low=low, high=high)
            parts.append((one, one))
    else:
        for part in text.replace(" ", "").split(","):
            first, dash, last = part.partition("-")
            try:
                pair = (int(first), int(last) if dash else int(first))
            except ValueError:
                raise _refuse(name, text, allowed) from None
            if not low <= pair[0] <= pair[1] or (high is not None and pair[1] > high):
                raise _refuse(name, text, allowed + ", each range low to high")
            parts.append(pair)
    ids = [i for first, last in parts for i in range(first, last + 1)]
    if not ids:
        raise _refuse(name, text, allowed)
    if merge:
        return tuple(sorted(set(ids)))
    if len(set(ids)) != len(ids):
        raise _refuse(name, text, allowed + ", each once")
    return tuple(ids)


def command_line(check: Callable[..., T], parse: Callable[[str], Any] = str, **bounds: Any) -> Callable[[str], T]:
    """An argparse type: ``check(parse(text), name, **bounds)``, its ConfigError told as argparse tells errors.

    For example ``type=command_line(integer, int, low=1)`` for a count.
    """
    def convert(text: str) -> T:
        try:
            value = parse(text)
        except (TypeError, ValueError):
            value = text
        try:
            return check(value, "value", **bounds)
        except ConfigError as err:
            raise argparse.ArgumentTypeError(f"must be {getattr(err, 'allowed', err)}, got {text!r}") from None
    convert.__name__ = check.__name__  # argparse names the type in its message: "invalid integer value"
    return convert
