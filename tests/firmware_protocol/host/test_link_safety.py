"""The link's safety functions end to end against the mock colony: limits, emergency stop, duplicates, keys."""

import can
import numpy as np
import pytest

from firmware_protocol import (
    CanTransport, DuplicateRobotError, Heartbeat, Identity, LatchReason, Link, LinkConfig, RobotState, RobotStatus,
    SettingError, StopReason,
)
from firmware_protocol.wire.can_codec import to_can_message
from firmware_protocol.wire.schema import PROTOCOL_VERSION
from firmware_protocol.mock import MockColony

from constant_physics import ConstantPhysics
from wires import unique_channel

R = 8
KEY = bytes(range(16))


def cycle_until(link, predicate, speeds, limit=200):
    for _ in range(limit):
        result = link.cycle(speeds)
        if predicate(result):
            return result
    raise AssertionError(f"condition not reached in {limit} cycles; status {link.status}")


def test_commands_beyond_the_limit_reach_the_wheels_cut_to_it_and_ramped(colony, wire):
    mock, link = colony(wire, config=LinkConfig(period_s=None, deadline_s=0.5, max_speed_mm_s=250))
    speeds = np.full((R, 2), 30000.0)
    cycle_until(link, lambda r: (mock.applied_speeds_mm_s() == 250).all(), speeds)
    assert np.abs(mock.applied_speeds_mm_s()).max() == 250
    assert link.counters.speed_limited >= R
    assert all(d.speed_clamps == 0 for d in link.counters.robots.values())  # the host never asked for more


def test_emergency_stop_is_confirmed_by_every_robot_and_names_the_one_that_is_silent(colony, wire):
    mock, link = colony(wire, watchdog_s=5.0)
    speeds = np.full((R, 2), 100.0)
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all(), speeds)
    mock.silence(4)  # hears and latches, but says nothing
    result = link.emergency_stop(StopReason.OPERATOR, timeout_s=0.3)
    assert result.unconfirmed == (4,) and result.confirmed == tuple(i for i in range(1, R + 1) if i != 4)
    assert not mock.applied_speeds_mm_s().any()
    assert all(mock.robot_state(i).latch_reason is not LatchReason.NONE for i in mock.robot_ids)
    assert link.counters.emergency_stops >= 0.3 / 0.02 / 2  # repeated until the timeout, every 20 ms
    result = link.cycle(speeds)
    assert set(result.status) <= {RobotStatus.STOPPED, RobotStatus.OFFLINE} and not mock.applied_speeds_mm_s().any()
    mock.silence(4, False)
    link.enable()
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all() and set(r.status) == {RobotStatus.ENABLED}, speeds)


def test_leaving_the_link_stops_every_robot_and_keeps_which_confirmed(colony):
    mock, link = colony("can", watchdog_s=5.0)
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all(), np.full((R, 2), 100.0))
    link.stop()
    assert link.stop_result is not None and link.stop_result.all_confirmed
    assert link.stop_result.confirmed == tuple(range(1, R + 1))
    assert all(mock.robot_state(i).latch_reason is not LatchReason.NONE for i in mock.robot_ids)


def test_diagnostics_of_every_robot_are_in_the_link_s_counters(colony, wire):
    mock, link = colony(wire, build_id=0x1234, status_every=1)
    cycle_until(link, lambda r: all(d.frames > 0 for d in link.counters.robots.values()), np.zeros((R, 2)))
    robots = link.counters.robots
    assert sorted(robots) == list(range(1, R + 1))
    for robot_id, diagnostics in robots.items():
        assert (diagnostics.unique_id, diagnostics.build_id) == (mock.unique_ids[robot_id], 0x1234)
        assert diagnostics.protocol_version == PROTOCOL_VERSION and diagnostics.latch_reason is LatchReason.NONE
        assert diagnostics.crc_failures == diagnostics.stale_releases == 0


def test_start_refuses_two_robots_answering_on_one_id_naming_both_unique_ids():
    mock, channel = MockColony(ConstantPhysics(), watchdog_s=5.0), unique_channel()
    mock.serve_can(channel)
    with mock, Link(CanTransport(interface="virtual", channel=channel), LinkConfig(period_s=None)) as link, \
            can.Bus(interface="virtual", channel=channel) as other:
        other.send(to_can_message(Identity(5, 0xCAFE0005, 1, PROTOCOL_VERSION)))  # a second robot flashed as 5
        with pytest.raises(DuplicateRobotError, match="robot id 5: unique ids 0xcafe0005 and ") as caught:
            link.start()  # the forged frame was queued first
        assert f"{mock.unique_ids[5]:#010x}" in str(caught.value)
        assert set(caught.value.unique_ids) == {0xCAFE0005, mock.unique_ids[5]}
        assert not link.running
    assert all(mock.robot_state(i).latch_reason is not LatchReason.NONE for i in mock.robot_ids)


def test_replayed_heartbeats_on_the_bus_leave_the_robots_driven():
    mock, channel = MockColony(ConstantPhysics(), watchdog_s=5.0), unique_channel()
    mock.serve_can(channel)
    config = LinkConfig(period_s=None, deadline_s=0.5)
    with mock, Link(CanTransport(interface="virtual", channel=channel), config) as link, \
            can.Bus(interface="virtual", channel=channel) as attacker:
        link.start()
        old = [Heartbeat(i, RobotState.BOOT, boot_id=mock.robot_state(i).boot_id) for i in mock.robot_ids]
        # An earlier boot's heartbeats, recorded when a host counting from 0 had sent a few cycles:
        # this host sent seq 1 lately too, but the robots have answered newer commands since.
        old += [Heartbeat(i, RobotState.RUNNING, last_command_seq=1, boot_id=mock.robot_state(i).boot_id ^ 1)
                for i in mock.robot_ids]
        speeds = np.full((R, 2), 100.0)
        cycle_until(link, lambda r: mock.applied_speeds_mm_s().all(), speeds)
        driven = 0
        for k in range(90):
            attacker.send(to_can_message(old[k % len(old)]))
            result = link.cycle(speeds)
            driven += set(result.status) <= {RobotStatus.ENABLED, RobotStatus.STALE}
        assert driven == 90 and link.counters.reboots == 0
        assert link.counters.replayed_heartbeats >= 45  # every earlier boot's at least


def test_a_key_on_classic_can_is_refused_naming_can_fd_and_serial():
    with CanTransport(interface="virtual", channel=unique_channel()) as transport:
        with pytest.raises(SettingError, match="CAN FD .* or a serial link"):
            Link(transport, LinkConfig(auth_key=KEY))


@pytest.mark.parametrize("wire", ["can_fd", "serial"])
def test_robots_that_require_a_key_are_driven_by_a_link_that_has_it(colony, wire):
    config = LinkConfig(period_s=None, deadline_s=0.5, auth_key=KEY)
    mock, link = colony(wire, config=config, auth_key=KEY, require_auth=True, status_every=1)
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all(), np.full((R, 2), 100.0))
    cycle_until(link, lambda r: link.counters.robots[1].frames > 0, np.full((R, 2), 100.0))
    assert all(d.unauthenticated == 0 for d in link.counters.robots.values())
    assert link.emergency_stop(timeout_s=1.0).all_confirmed  # the stop itself is never signed
