"""A controller's compiled twin: its ``act`` for one robot as a compiled function, for compiled population loops.

Evaluating many controllers over many steps (fitness evolution) runs the controller inside
the compiled step loop instead of calling ``act`` from Python every step. A controller that
offers this has a ``twin()`` method returning a :class:`Twin`: a function compiled for
:data:`SIGNATURE` and the parameter vector it reads. The loop calls
``function(params, obs, i, scratch)`` for robot i, where ``obs`` holds every robot's float32
readings and ``scratch`` is float64 working space of that robot, and gets the wheel speeds
``(left, right)``; they must equal ``act``'s float32 actions (widened to float64) to the bit,
so that a population run and a rollout of the same controllers agree.

A new controller gets a twin by defining ``twin()`` beside its class (returning
``Twin(compiled(its_function), params)``); one compiled loop serves every twin, since the
function is passed as a first-class function of this signature.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numba import types

__all__ = ["SIGNATURE", "FUNCTION_TYPE", "Twin", "HasTwin", "twin_of", "compiled"]

SIGNATURE = types.UniTuple(types.float64, 2)(
    types.float64[::1], types.float32[:, ::1], types.int64, types.float64[::1]
)
"""``(params, obs, i, scratch) -> (left, right)``: robot i's wheel speeds, world units per second."""

FUNCTION_TYPE = types.FunctionType(SIGNATURE)
"""The type a compiled loop declares for its twin argument."""


def compiled(function: Any) -> Any:
    """``function`` (a numba dispatcher) compiled for :data:`SIGNATURE`, or loaded from the disk cache,
    once: twins are compiled when first asked for, not when their module is imported."""
    if SIGNATURE.args not in function.overloads:
        function.compile(SIGNATURE)
    return function


@dataclass(frozen=True, slots=True)
class Twin:
    """A compiled ``act`` and what it reads.

    Attributes:
        function: a numba function compiled for :data:`SIGNATURE`.
        params: (K,) float64 parameters of this controller, as ``function`` reads them.
        scratch: float64 working space ``function`` needs per robot (hidden units, say).
    """

    function: Any
    params: np.ndarray
    scratch: int = 1


@runtime_checkable
class HasTwin(Protocol):
    """A controller that offers a compiled twin."""

    def twin(self) -> Twin:
        """The compiled form of this controller's ``act``."""
        ...


def twin_of(controller: object) -> Twin | None:
    """``controller.twin()``, or None for a controller without one."""
    return controller.twin() if isinstance(controller, HasTwin) else None
