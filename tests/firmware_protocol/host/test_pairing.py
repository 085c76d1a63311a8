"""The pairing window's exact length, and a robot that rebooted while offline losing its half-assembled
report: against the public behaviour of SensorAssembler and LinkSession (push, waiting, forget, receive)."""

import numpy as np
import pytest

from firmware_protocol import (
    DropReason, Heartbeat, HealthFlags, LinkConfig, LinkSession, RobotState, RobotStatus, SensorAssembler,
    SensorReport, SensorStatus,
)
from firmware_protocol.host.assembler import PAIRING_WINDOW

IDS = (1, 2, 3)


def _report(seq, robot=1, base=0.0):
    return SensorReport(robot, seq, np.arange(7) * 10.0 + seq + base)


def test_the_pairing_window_is_64_cycles_1_3_s_at_50_hz():
    assert PAIRING_WINDOW == 64


@pytest.mark.parametrize("newer", [PAIRING_WINDOW - 1, PAIRING_WINDOW])
def test_a_half_pairs_until_a_half_a_whole_window_newer_arrives_and_not_after(newer):
    assembler = SensorAssembler()
    low, high = _report(0).halves()
    later = _report(newer).halves()[1]
    assembler.push(low)
    assembler.push(later)
    if newer < PAIRING_WINDOW:  # one cycle short of the window: still waiting, and it pairs
        assert assembler.waiting(1) == (low, later) and not assembler.dropped
        assert assembler.push(high) == _report(0)
    else:  # a whole window newer: low is dropped as unpaired
        assert assembler.waiting(1) == (later,) and assembler.dropped == {DropReason.UNPAIRED: 1}


def test_duplicates_are_recognised_over_a_whole_window_of_published_cycles():
    assembler = SensorAssembler()
    for seq in range(PAIRING_WINDOW):  # 64 cycles published, the oldest is cycle 0
        for half in _report(seq).halves():
            assembler.push(half)
    assert assembler.published == PAIRING_WINDOW
    assert assembler.push(_report(0).halves()[0]) is None
    assert assembler.dropped == {DropReason.DUPLICATE: 1} and assembler.waiting(1) == ()
    assembler.push(_report(PAIRING_WINDOW).halves()[0])  # the window moves on: cycle 0 leaves it
    assembler.push(_report(PAIRING_WINDOW).halves()[1])
    assembler.push(_report(1).halves()[0])
    assert assembler.dropped == {DropReason.DUPLICATE: 2}


def test_forget_drops_a_rebooted_robots_half_so_the_new_boot_never_pairs_with_it():
    assembler = SensorAssembler()
    old_low, _ = _report(5, robot=2).halves()
    assembler.push(old_low)
    assembler.forget(2)
    assert assembler.waiting(2) == ()
    new_low, new_high = _report(5, robot=2, base=1000.0).halves()
    assert assembler.push(new_high) is None  # not paired with the old boot's half
    assert assembler.push(new_low) == _report(5, robot=2, base=1000.0)


def hello(robot_id, boot_id=7, state=RobotState.IDLE):
    return Heartbeat(robot_id, state, HealthFlags(0), boot_id=boot_id)


def test_a_robot_that_rebooted_while_offline_loses_its_half_assembled_report():
    session = LinkSession(LinkConfig(robot_ids=IDS, offline_after_s=0.5))
    for robot_id in IDS:
        session.receive(hello(robot_id), 0.99)
    session.check_hello()
    session.enable()
    seq, _ = session.open_cycle(np.full((3, 2), 50.0), 1.0)
    for robot_id in (1, 2):
        session.receive(SensorReport(robot_id, seq, np.arange(7.0), SensorStatus.MOTORS_ENABLED), 1.0)
    old_low, _ = SensorReport(3, seq + 1, np.arange(7.0) + 500, SensorStatus.MOTORS_ENABLED).halves()
    session.receive(old_low, 1.0)  # half of a report; then robot 3 falls silent
    session.close_cycle(1.001, started_s=1.0, late_s=0.0)
    for robot_id in (1, 2):
        session.receive(hello(robot_id), 1.55)
    session.open_cycle(np.full((3, 2), 50.0), 1.6)
    session.close_cycle(1.601, started_s=1.6, late_s=0.0)
    assert session.records[3].status is RobotStatus.OFFLINE
    assert session.assembler.waiting(3) == (old_low,)
    session.receive(hello(3, boot_id=8, state=RobotState.BOOT), 1.7)  # back, with a new boot: a hello is no evidence
    seq, _ = session.open_cycle(np.full((3, 2), 50.0), 1.75)
    # The new boot's heartbeat names the command it took: the reboot is believed, the old boot's half forgotten.
    session.receive(Heartbeat(3, RobotState.STOPPED, HealthFlags(0), seq, boot_id=8), 1.76)
    assert session.records[3].status is RobotStatus.REBOOTED
    assert session.assembler.waiting(3) == ()
