"""Drives a mock colony of C firmware robots on every wire with traffic faults, health faults and a
reboot; run by test_firmware_c.py under AddressSanitizer and UndefinedBehaviorSanitizer (the library
named by COLONY_C_FIRMWARE_LIBRARY, ASan's runtime preloaded). Prints "<wire> ok" per wire."""

import numpy as np

from firmware_protocol import HealthFlags, Link, LinkConfig
from firmware_protocol.mock import FaultPlan, MockColony

from constant_physics import ConstantPhysics
from wires import open_wire

for wire in ("can", "can_fd", "serial"):
    plan = FaultPlan(
        drop=0.02, duplicate=0.05, reorder=0.05, corrupt_serial=0.02, truncate_serial=0.02, bus_error_every=25, seed=3,
        health=((2, 0.2, HealthFlags.MOTOR_FAULT), (3, 0.3, HealthFlags.LOW_BATTERY | HealthFlags.BUS_ERROR)),
    )
    mock = MockColony(ConstantPhysics(), watchdog_s=2.0, firmware="c", faults=plan)
    link = Link(open_wire(wire, mock), LinkConfig(period_s=None, deadline_s=0.05))
    with mock, link:
        link.start()
        for _ in range(80):
            link.cycle(np.full((8, 2), 40.0))
        mock.reboot(4)
        for _ in range(20):
            link.cycle(np.full((8, 2), 40.0))
        assert mock.failure is None, mock.failure
        assert link.counters.faults >= 1 and link.counters.reports_fresh > 500, link.counters
    print(wire, "ok", flush=True)
