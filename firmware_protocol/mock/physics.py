"""The plug point between a mock colony and the world its robots move in.

:class:`~firmware_protocol.mock.MockColony` drives any object of this shape; the colony package
plugs in its simulator core, tests plug in a constant stand-in. firmware_protocol never imports
an implementation. Robots are indexed ``0..R-1`` in robot-id order.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Physics"]


@runtime_checkable
class Physics(Protocol):
    """The simulated world of a mock colony's robots, indexed 0..R-1 in robot-id order.

    Attributes:
        dt_s: the tick the mock colony advances it by, seconds.
    """

    dt_s: float

    @property
    def num_robots(self) -> int:
        """Number of robots R."""
        ...

    def advance(self, speeds_mm_s: np.ndarray) -> None:
        """Advance by ``dt_s`` with (R, 2) float64 wheel speeds actually applied, mm/s (0 when stopped)."""
        ...

    def ranges_mm(self) -> np.ndarray:
        """Return the (R, 7) float32 current range readings, mm."""
        ...

    def wheel_travel_mm(self) -> np.ndarray:
        """Return the (R, 2) float64 cumulative wheel travel (left, right) since creation, mm."""
        ...
