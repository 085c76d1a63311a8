"""The robot's counters have one list, the wire's; the host's and the mock's records keep to it."""

import dataclasses

from firmware_protocol.host.robot_diagnostics import RobotDiagnostics
from firmware_protocol.mock.robot_firmware import FirmwareCounters
from firmware_protocol.wire.robot_status import COUNTER_BITS


def test_every_counter_the_robot_reports_is_kept_by_the_host_and_counted_by_the_mock():
    host = {f.name for f in dataclasses.fields(RobotDiagnostics)}
    mock = {f.name for f in dataclasses.fields(FirmwareCounters)}
    assert set(COUNTER_BITS) <= host, set(COUNTER_BITS) - host
    assert set(COUNTER_BITS) <= mock, set(COUNTER_BITS) - mock
    assert mock - set(COUNTER_BITS) == {"send_failures"}  # the firmware's own, never on the wire
