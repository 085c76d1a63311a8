"""The link against the mock colony on every wire: driving, faults, shutdown, resources."""

import os
import signal
import threading
import time

import can
import numpy as np
import pytest
import serial

from firmware_protocol import (
    SCHEMA_HASH,
    CanTransport,
    DropReason,
    EmergencyStop,
    HealthFlags,
    Link,
    LinkConfig,
    LinkError,
    LinkTimeoutError,
    RobotState,
    RobotStatus,
    SensorStatus,
    StopReason,
    TransportError,
    VersionMismatchError,
)
from firmware_protocol.wire.can_codec import to_can_message
from firmware_protocol.mock import FaultPlan, MockColony

from wires import open_wire, unique_channel
from constant_physics import ConstantPhysics, constant_ranges_mm

R = 8
SPEEDS = np.tile([120.0, 80.0], (R, 1))
RANGES = constant_ranges_mm(R)
DECODER_REASONS = [r for r in DropReason if r not in (DropReason.UNPAIRED, DropReason.DUPLICATE)]


def eventually(predicate, timeout_s=3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def quiesce(mock, settle_s=0.2):
    """Silence every robot and let frames in flight arrive, so both sides' counts are final.

    The robots first get ``settle_s`` to answer the last commands: a report the mock makes after
    silence() is never sent and would be neither late nor damaged.
    """
    time.sleep(settle_s)
    for robot_id in mock.robot_ids:
        mock.silence(robot_id)
    time.sleep(settle_s)


def counts_match(link, mock):
    """The counter table's first row: every report the link misses, and is not late, was damaged."""
    counters = link.counters
    return counters.reports_missing - counters.late_reports == mock.injected.damaged_reports


def cycle_until(link, predicate, limit=200, speeds=SPEEDS):
    for _ in range(limit):
        result = link.cycle(speeds)
        if predicate(result):
            return result
    raise AssertionError(f"condition not reached in {limit} cycles; status {link.status}")


def test_cycles_drive_every_robot_and_deliver_its_ranges_and_odometry(colony, wire):
    mock, link = colony(wire)
    assert set(link.status.values()) == {RobotStatus.ENABLED}
    results = [link.cycle(SPEEDS) for _ in range(20)]
    assert all(r.fresh.all() for r in results)
    assert all(np.array_equal(r.ranges_mm, RANGES) for r in results)
    assert np.array_equal(mock.applied_speeds_mm_s(), SPEEDS)
    assert [r.seq for r in results] == list(range(20))
    assert (results[-1].travel_mm >= 0).all() and not np.isnan(results[-1].travel_mm).any()
    counters = link.counters
    assert (counters.cycles, counters.reports_fresh, counters.reports_missing) == (20, 160, 0)
    assert counters.commands_sent == 160 and counters.dropped_total == 0


def test_stop_commands_every_robot_to_stop_and_is_idempotent(colony, wire):
    mock, link = colony(wire)
    cycle_until(link, lambda r: True)
    assert eventually(lambda: mock.applied_speeds_mm_s().any())
    link.stop()
    link.stop()
    assert eventually(lambda: not mock.applied_speeds_mm_s().any())
    assert eventually(lambda: all(mock.robot_state(i).state is RobotState.STOPPED for i in mock.robot_ids))
    with pytest.raises(LinkError, match="stopped"):
        link.cycle(SPEEDS)


def driving(colony, wire, **options):
    """A colony whose robots are all driven, with a watchdog long enough to see what stop() did."""
    mock, link = colony(wire, watchdog_s=5.0, **options)
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all())
    return mock, link


def watch_sends(link, before):
    """Wrap the link's CAN bus send: each frame is listed, then ``before(sent)`` runs, then it is sent."""
    bus, sent = link.transport.bus, []
    send = bus.send

    def watched(frame, timeout=None):
        sent.append(frame)
        before(sent)
        return send(frame, timeout)

    bus.send = watched
    return sent


def test_one_failed_can_send_at_stop_does_not_keep_the_other_frames_back(colony):
    mock, link = driving(colony, "can")

    def flaky(sent):
        if len(sent) == 1:
            raise can.CanOperationError("Failed to transmit: [Errno 105] No buffer space available")

    sent = watch_sends(link, flaky)
    link.stop()
    assert sent[0].arbitration_id == to_can_message(EmergencyStop(StopReason.HOST_SHUTDOWN)).arbitration_id  # first
    assert len(sent) == (R + 1) * link.counters.emergency_stops and link.counters.transport_errors == 1
    assert link.stop_result.all_confirmed  # the stop commands latched them; each robot's Status said so
    assert eventually(lambda: not mock.applied_speeds_mm_s().any())


def test_one_robots_failed_port_at_stop_does_not_keep_the_others_from_stopping(colony):
    mock, link = driving(colony, "serial_per_robot")

    def broken(data):
        raise serial.SerialException("device disconnected")

    link.transport._ports[0].port.write = broken
    link.stop()
    assert eventually(lambda: not mock.applied_speeds_mm_s()[1:].any())
    # Robot 1's emergency stop and its stop command failed in every round until the stop timed out.
    assert link.stop_result.unconfirmed == (1,) and link.stop_result.confirmed == tuple(range(2, R + 1))
    assert link.counters.transport_errors == 2 * link.counters.emergency_stops >= 4


def test_a_failing_bus_log_does_not_cut_the_stop_short():
    class FailingLog(can.Listener):
        failing = False

        def on_message_received(self, msg):
            if self.failing:
                raise OSError("disk full")

    mock, log, channel = MockColony(ConstantPhysics(), watchdog_s=5.0), FailingLog(), unique_channel()
    mock.serve_can(channel)
    with mock, Link(CanTransport(interface="virtual", channel=channel, listeners=[log]),
                    LinkConfig(period_s=None, deadline_s=0.5)) as link:
        link.start()
        cycle_until(link, lambda r: mock.applied_speeds_mm_s().all())
        log.failing = True
        sent = link.transport.counters.frames_sent
        commands = link.counters.commands_sent
        link.stop()
        rounds = link.counters.emergency_stops
        assert link.transport.counters.frames_sent - sent == (R + 1) * rounds
        assert link.counters.commands_sent - commands == R * rounds  # they went out; only their log entries failed
        assert link.stop_result is not None  # unconfirmed: the log's failure on receive ended the receive thread
        assert eventually(lambda: not mock.applied_speeds_mm_s().any())


def test_a_signal_during_stop_is_held_until_every_stop_frame_is_out(colony):
    mock, link = driving(colony, "can")

    def signalled(sent):
        if len(sent) == 1:
            os.kill(os.getpid(), signal.SIGTERM)  # a second Ctrl-C or SIGTERM while stopping

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    sent = watch_sends(link, signalled)
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        with pytest.raises(KeyboardInterrupt):
            link.stop()
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert len(sent) == (R + 1) * link.counters.emergency_stops and link.transport.closed
    assert eventually(lambda: not mock.applied_speeds_mm_s().any())


def test_a_stop_cut_short_is_done_again_by_the_next_call(colony):
    mock, link = driving(colony, "can")

    def interrupted(sent):
        if len(sent) == 1:
            raise KeyboardInterrupt  # as a signal off the main thread's hold would

    sent = watch_sends(link, interrupted)
    with pytest.raises(KeyboardInterrupt):
        link.stop()
    link.stop()
    link.stop()
    assert len(sent) == 1 + (R + 1) * (link.counters.emergency_stops - 1)  # the round cut short, then the stop
    assert link.stop_result.all_confirmed
    assert eventually(lambda: not mock.applied_speeds_mm_s().any())


def test_a_paused_host_trips_every_watchdog_and_enable_drives_again(colony, wire):
    mock, link = colony(wire, watchdog_s=0.1)
    link.cycle(SPEEDS)
    assert eventually(lambda: all(mock.robot_state(i).watchdog_tripped for i in mock.robot_ids))
    assert not mock.applied_speeds_mm_s().any()
    result = cycle_until(link, lambda r: set(r.status) == {RobotStatus.WATCHDOG})
    assert link.counters.watchdog_trips == R
    link.cycle(SPEEDS)
    assert not mock.applied_speeds_mm_s().any()  # stop commands, latched anyway
    link.enable()
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all())
    assert not any(mock.robot_state(i).watchdog_tripped for i in mock.robot_ids)
    assert set(link.cycle(SPEEDS).status) == {RobotStatus.ENABLED}
    assert result.fresh.all()


def test_a_rebooted_robot_is_detected_and_not_driven_until_enabled(colony, wire):
    mock, link = colony(wire)
    link.cycle(SPEEDS)
    mock.reboot(3)
    cycle_until(link, lambda r: r.status[2] is RobotStatus.REBOOTED)
    for _ in range(3):
        link.cycle(SPEEDS)
    speeds = mock.applied_speeds_mm_s()
    assert not speeds[2].any() and speeds[[0, 1, 3]].all()
    assert link.counters.reboots == 1 and mock.injected.reboots == 1
    link.enable([3])
    cycle_until(link, lambda r: mock.applied_speeds_mm_s()[2].all() and r.status[2] is RobotStatus.ENABLED)


def test_a_robot_whose_boot_heartbeat_is_lost_never_moves_before_enable(colony, wire):
    # The next heartbeat, with the new boot id, comes 0.5 s after the reboot: cycles run meanwhile.
    # The long watchdog keeps a stalled machine from tripping the other robots.
    mock, link = colony(wire, watchdog_s=2.0, heartbeat_s=0.5)
    cycle_until(link, lambda r: mock.applied_speeds_mm_s()[2].all())
    mock.silence(3)
    silenced = mock.injected.silenced
    mock.reboot(3)
    assert eventually(lambda: mock.injected.silenced > silenced)  # the BOOT heartbeat is lost
    mock.silence(3, False)
    moved, deadline = [], time.monotonic() + 10.0
    while link.status[3] is not RobotStatus.REBOOTED and time.monotonic() < deadline:
        link.cycle(SPEEDS)  # robot 3 still gets ENABLE until its next heartbeat shows the new boot
        moved.append(bool(mock.applied_speeds_mm_s()[2].any()))
    assert link.status[3] is RobotStatus.REBOOTED and link.counters.reboots == 1
    for _ in range(3):
        link.cycle(SPEEDS)
        moved.append(bool(mock.applied_speeds_mm_s()[2].any()))
    assert len(moved) > 3 and not any(moved)
    link.enable([3])
    cycle_until(link, lambda r: mock.applied_speeds_mm_s()[2].all() and r.status[2] is RobotStatus.ENABLED)


def test_a_silent_robot_goes_offline_and_is_sent_stop(colony, wire):
    config = LinkConfig(period_s=None, deadline_s=0.02, offline_after_s=0.2)
    mock, link = colony(wire, config=config)
    link.cycle(SPEEDS)
    mock.silence(5)
    cycle_until(link, lambda r: r.status[4] is RobotStatus.OFFLINE)
    assert link.status[5] is RobotStatus.OFFLINE
    for _ in range(3):
        link.cycle(SPEEDS)
    assert not mock.applied_speeds_mm_s()[4].any() and mock.injected.silenced > 0
    mock.silence(5, False)
    link.enable([5])
    cycle_until(link, lambda r: r.fresh[4] and r.status[4] is RobotStatus.ENABLED)


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_an_unplugged_robot_goes_offline_trips_and_rejoins_after_enable(colony, wire):
    # A robot watchdog shorter than the unplug: it trips while the host cannot reach it. Watchdog
    # and offline limits of a second: a stalled machine must not trip or lose the other robots.
    config = LinkConfig(period_s=0.02, stale_after=1000, offline_after_s=1.0)
    mock, link = colony(wire, config=config, watchdog_s=1.0)
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all())
    mock.unplug(3, 2.5)
    cycle_until(link, lambda r: r.status[2] is RobotStatus.OFFLINE)
    assert eventually(lambda: mock.robot_state(3).watchdog_tripped)
    result = cycle_until(link, lambda r: r.status[2] is not RobotStatus.OFFLINE, limit=500)
    assert result.status[2] is RobotStatus.WATCHDOG  # re-admitted: its heartbeat is compatible and says why it stopped
    assert not mock.applied_speeds_mm_s()[2].any()
    counters = link.counters
    assert counters.rejoins == 1 and counters.watchdog_trips == 1
    link.enable([3])
    cycle_until(link, lambda r: mock.applied_speeds_mm_s()[2].all() and r.status[2] is RobotStatus.ENABLED)
    quiesce(mock)
    assert eventually(lambda: counts_match(link, mock), timeout_s=5.0)
    counters, injected = link.counters, mock.injected
    assert injected.unplugs == 1 and injected.unplugged_commands > 0
    assert counters.reports_missing - counters.late_reports == injected.damaged_reports > 0


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_a_robot_unplugged_by_the_fault_plan_rejoins_with_its_watchdog_untripped(colony, wire):
    plan = FaultPlan(unplug=((3, 1.0, 2.0),), seed=16)  # robot 3, from 1 s after the mock started, for 2 s
    config = LinkConfig(period_s=0.02, stale_after=1000, offline_after_s=1.0)
    mock, link = colony(wire, faults=plan, config=config, watchdog_s=5.0)
    cycle_until(link, lambda r: r.status[2] is RobotStatus.OFFLINE, limit=500)
    result = cycle_until(link, lambda r: r.status[2] is not RobotStatus.OFFLINE, limit=500)
    assert result.status[2] is RobotStatus.REJOINED and link.counters.rejoins == 1
    assert not mock.robot_state(3).watchdog_tripped
    # Its watchdog outlasted the unplug, so it drove on until the host's stop commands reached it again.
    cycle_until(link, lambda r: not mock.applied_speeds_mm_s()[2].any() and r.status[2] is RobotStatus.REJOINED)
    link.enable([3])
    cycle_until(link, lambda r: mock.applied_speeds_mm_s()[2].all() and r.status[2] is RobotStatus.ENABLED)
    quiesce(mock)
    assert eventually(lambda: counts_match(link, mock), timeout_s=5.0)
    counters, injected = link.counters, mock.injected
    assert injected.unplugs == 1 and counters.watchdog_trips == 0
    assert counters.reports_missing - counters.late_reports == injected.damaged_reports > 0


def test_a_robot_of_another_schema_is_refused_at_start(colony, wire):
    mock, link = colony(wire, start=False, schema_hashes={4: SCHEMA_HASH ^ 0x0101})
    with pytest.raises(VersionMismatchError, match=f"robot 4 has schema hash {SCHEMA_HASH ^ 0x0101:#06x}, this host"):
        link.start()
    assert not link.running
    assert eventually(lambda: all(mock.robot_state(i).state is RobotState.STOPPED for i in mock.robot_ids))


def test_a_robot_that_never_speaks_times_out_start_naming_it(colony):
    mock = MockColony(ConstantPhysics())
    mock.silence(6)
    transport = open_wire("can", mock)
    with mock, Link(transport, LinkConfig(hello_timeout_s=0.3)) as link:
        with pytest.raises(LinkTimeoutError, match=r"no heartbeat from robots \[6\] within 0.3 s"):
            link.start()
    assert transport.closed


@pytest.mark.parametrize(
    ("wire", "plan"),
    [
        ("can", FaultPlan(drop=0.05, seed=11)),
        ("can_fd", FaultPlan(drop=0.05, seed=12)),
        ("serial", FaultPlan(drop=0.05, corrupt_serial=0.05, truncate_serial=0.01, seed=13)),
        ("serial_per_robot", FaultPlan(drop=0.05, corrupt_serial=0.05, seed=14)),
    ],
)
def test_drops_and_corruption_are_counted_as_injected_and_never_delivered(colony, wire, plan):
    mock, link = colony(wire, faults=plan, config=LinkConfig(period_s=None, deadline_s=0.05, stale_after=1000))
    results = [link.cycle(SPEEDS) for _ in range(40)]
    quiesce(mock)  # stragglers count as late before the snapshot
    counters, injected = link.counters, mock.injected
    assert injected.damaged_reports > 0
    assert counters.reports_missing - counters.late_reports == injected.damaged_reports
    assert sum(counters.dropped[r] for r in DECODER_REASONS) == injected.corrupted + injected.truncated
    for result in results:
        assert np.array_equal(result.ranges_mm[result.fresh], RANGES[result.fresh])
        assert np.isnan(result.ranges_mm[~result.fresh]).all()
    assert counters.reports_fresh == 40 * R - counters.reports_missing
    lost = injected.dropped + injected.corrupted + injected.truncated  # the last ones per robot: no gap seen
    assert counters.frame_gaps == link.transport.counters.frame_gaps
    assert (0 < counters.frame_gaps <= lost) if wire.startswith("serial") else counters.frame_gaps == 0


def test_duplicated_frames_are_counted_and_delivered_once(colony, wire):
    mock, link = colony(wire, faults=FaultPlan(duplicate=0.1, seed=5))
    results = [link.cycle(SPEEDS) for _ in range(30)]
    quiesce(mock)
    assert all(r.fresh.all() for r in results)
    counters = link.counters
    assert counters.duplicates == mock.injected.duplicated_sensor_frames > 0
    assert counters.reports_fresh == 30 * R and counters.late_reports == 0


def test_reordered_and_delayed_frames_still_deliver_exact_reports(colony, wire):
    mock, link = colony(wire, faults=FaultPlan(reorder=0.3, delay_s=(0.0, 0.004), seed=6))
    results = [link.cycle(SPEEDS) for _ in range(30)]
    assert all(r.fresh.all() and np.array_equal(r.ranges_mm, RANGES) for r in results)
    assert mock.injected.reordered > 0 and mock.injected.delayed > 0


def test_reports_delayed_over_a_period_are_late_not_lost(colony, wire):
    # Up to 30 ms on a 20 ms period: on classic CAN the halves of consecutive cycles interleave.
    config = LinkConfig(period_s=0.02, stale_after=1000)
    mock, link = colony(wire, faults=FaultPlan(delay_s=(0.0, 0.03), seed=15), config=config)
    results = [link.cycle(SPEEDS) for _ in range(60)]
    quiesce(mock)
    # On a loaded machine the last reports may take longer than quiesce() waits: late, still.
    assert eventually(lambda: counts_match(link, mock), timeout_s=5.0)
    counters, injected = link.counters, mock.injected
    assert injected.damaged_reports == 0 and injected.delayed > 0
    assert counters.late_reports > 0  # the delay did push reports past their deadlines
    assert counters.reports_missing - counters.late_reports == injected.damaged_reports
    assert counters.dropped[DropReason.UNPAIRED] == 0 and counters.dropped_total == 0
    assert counters.seq_gaps == 0 and counters.reports_fresh == 60 * R - counters.reports_missing
    for result in results:
        assert np.array_equal(result.ranges_mm[result.fresh], RANGES[result.fresh])


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_robots_answering_after_the_deadline_are_waited_for_and_their_reports_are_fresh(colony, wire):
    # Every frame 60 ms late, in order: the robots answer after the 10 ms deadline, within the limit.
    config = LinkConfig(period_s=None, deadline_s=0.01, wait_limit_s=2.0, stale_after=1000)
    mock, link = colony(wire, faults=FaultPlan(delay_s=(0.06, 0.06), seed=3), config=config)
    results = [link.cycle(SPEEDS) for _ in range(5)]
    assert all(r.fresh.all() and np.array_equal(r.ranges_mm, RANGES) and r.elapsed_s >= 0.06 for r in results)
    counters = link.counters
    assert (counters.overtime_reports, counters.late_reports, counters.deadline_misses) == (5 * R, 0, 0)


@pytest.mark.parametrize(
    ("now", "owed", "drained", "heard", "over"),
    [
        (0.5, False, 0.6, 0.0, False),   # before the deadline (1): every report is waited for
        (1.5, True, 1.6, 0.0, False),    # past it, a report owed
        (1.5, False, 0.9, 0.0, False),   # nothing owed, but the receive thread has not looked since the deadline
        (1.5, False, 1.2, 1.3, False),   # it looked, then took a frame: what came behind it is read first
        (1.5, False, 1.3, 1.2, True),    # nothing owed, nothing waiting since the last frame
        (2.0, True, 0.0, 1.9, True),     # the limit (2), whatever is owed
    ],
)
def test_a_cycle_waits_past_its_deadline_only_for_what_is_owed_or_still_waiting(now, owed, drained, heard, over):
    from firmware_protocol.host.link import waited_enough

    assert waited_enough(now, 1.0, 2.0, owed, drained, heard) is over


def test_a_robot_that_stopped_answering_is_waited_for_until_it_is_stale(colony):
    config = LinkConfig(period_s=None, deadline_s=0.01, wait_limit_s=0.5, stale_after=2, offline_after_s=30.0)
    mock, link = colony("can", config=config)
    cycle_until(link, lambda r: r.fresh.all())
    mock.silence(4)
    results = [link.cycle(SPEEDS) for _ in range(4)]
    assert [r.status[3] for r in results] == [RobotStatus.ENABLED] + [RobotStatus.STALE] * 3
    assert not any(r.fresh[3] for r in results) and all(r.fresh[[0, 1, 2, 4, 5, 6, 7]].all() for r in results)
    # Owed while ENABLED: the cycle waits to its limit. Stale, it owes nothing: the cycle ends once the
    # receive thread has found nothing more waiting, long before the limit (0.5 s against some 10 ms).
    assert [r.elapsed_s >= 0.5 for r in results] == [True, True, False, False]


def test_bus_errors_are_counted_and_survived(colony, wire):
    mock, link = colony(wire, faults=FaultPlan(bus_error_every=10))
    results = [link.cycle(SPEEDS) for _ in range(20)]
    quiesce(mock)
    assert all(r.fresh.all() for r in results)
    counters, injected = link.counters, mock.injected
    seen = counters.bus_errors if wire.startswith("can") else counters.dropped[DropReason.FRAMING]
    assert seen == injected.bus_errors > 0


def test_a_bus_off_or_hang_up_surfaces_as_a_transport_error(colony, wire):
    mock, link = colony(wire, config=LinkConfig(period_s=None, deadline_s=0.02))
    link.cycle(SPEEDS)
    mock.bus_off()
    with pytest.raises(TransportError) as excinfo:
        for _ in range(200):
            link.cycle(SPEEDS)
    assert isinstance(excinfo.value, LinkError) and excinfo.value.__cause__ is not None
    assert link.counters.transport_errors >= 1


class _FailingTransport(CanTransport):
    """A CAN transport whose receive breaks on demand, as a bug in a driver would."""

    fail = False

    def _recv(self, timeout_s):
        if self.fail:
            raise RuntimeError("driver bug")
        return super()._recv(timeout_s)


def test_a_dead_receive_thread_surfaces_as_a_link_error():
    channel = unique_channel()
    mock = MockColony(ConstantPhysics())
    mock.serve_can(channel)
    transport = _FailingTransport(interface="virtual", channel=channel)
    with Link(transport, LinkConfig(period_s=None, deadline_s=0.05)) as link, mock:
        link.start()
        link.cycle(SPEEDS)
        transport.fail = True
        with pytest.raises(LinkError, match="receive thread died: RuntimeError: driver bug") as excinfo:
            for _ in range(100):
                link.cycle(SPEEDS)
        assert not isinstance(excinfo.value, TransportError) and not link.running


def test_sequence_numbers_wrap_without_gaps(colony):
    mock, link = colony("can", config=LinkConfig(period_s=None, deadline_s=0.5, first_seq=65530))
    seqs = [link.cycle(SPEEDS).seq for _ in range(12)]
    assert seqs == [65530, 65531, 65532, 65533, 65534, 65535, 0, 1, 2, 3, 4, 5]
    counters = link.counters
    assert (counters.reports_fresh, counters.seq_gaps, counters.reordered) == (12 * R, 0, 0)


def test_the_period_is_kept_on_an_absolute_schedule(colony):
    mock, link = colony("can", config=LinkConfig(period_s=0.02))
    results = [link.cycle(SPEEDS) for _ in range(10)]
    assert results[-1].started_s - results[0].started_s >= 9 * 0.02 - 1e-3
    assert all(r.late_s >= 0 for r in results)


def test_sigterm_stops_the_link_and_the_robots(colony):
    mock, link = colony("can")
    with pytest.raises(SystemExit) as excinfo, link.stop_on_signals():
        for _ in range(1000):
            link.cycle(SPEEDS)
            os.kill(os.getpid(), signal.SIGTERM)
    assert excinfo.value.code == 128 + signal.SIGTERM and not link.running
    assert eventually(lambda: not mock.applied_speeds_mm_s().any())


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_starting_and_stopping_100_times_leaves_no_threads_or_descriptors(wire):
    def once():
        mock = MockColony(ConstantPhysics(), heartbeat_s=0.02)
        transport = open_wire(wire, mock)
        # The link listens one of the robots' heartbeat periods at start for a second robot on an id.
        with mock, Link(transport, LinkConfig(period_s=None, deadline_s=0.5, heartbeat_s=0.02)) as link:
            link.start()
            link.cycle(SPEEDS)

    once()
    threads, fds = set(threading.enumerate()), set(os.listdir("/proc/self/fd"))
    for _ in range(100):
        once()
    assert eventually(lambda: set(threading.enumerate()) <= threads, 2.0)
    assert set(os.listdir("/proc/self/fd")) <= fds


def test_concurrent_stops_send_the_stop_frames_once(colony):
    mock, link = driving(colony, "can")
    sent = watch_sends(link, lambda sent: time.sleep(0.005))
    commands = link.counters.commands_sent
    started = time.monotonic()
    threads = [threading.Thread(target=link.stop) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(5.0)
    rounds = link.counters.emergency_stops
    assert len(sent) == (R + 1) * rounds and link.counters.commands_sent - commands == R * rounds
    # One stop's rounds go out every 20 ms (a round's 9 sends take 45 ms here); a second stop would add its own at once.
    assert rounds <= 1 + (time.monotonic() - started) / 0.02
    assert link.counters.transport_errors == 0 and link.stop_result.all_confirmed
    assert eventually(lambda: not mock.applied_speeds_mm_s().any())


def test_an_operators_emergency_stop_on_the_bus_is_seen_and_not_overridden():
    mock, channel = MockColony(ConstantPhysics(), watchdog_s=5.0), unique_channel()
    mock.serve_can(channel)
    with mock, Link(CanTransport(interface="virtual", channel=channel), LinkConfig(period_s=None, deadline_s=0.5)) as link, \
            can.Bus(interface="virtual", channel=channel) as operator:
        link.start()
        cycle_until(link, lambda r: mock.applied_speeds_mm_s().all())
        operator.send(to_can_message(EmergencyStop(StopReason.OPERATOR)))
        cycle_until(link, lambda r: set(r.status) == {RobotStatus.STOPPED})
        for _ in range(10):  # the link keeps commanding stop; nothing re-enables the robots
            link.cycle(SPEEDS)
        assert not mock.applied_speeds_mm_s().any()
        link.enable()
        cycle_until(link, lambda r: mock.applied_speeds_mm_s().all())
        assert set(link.status.values()) == {RobotStatus.ENABLED}


@pytest.mark.parametrize("wire", ["serial", "serial_per_robot"])
def test_reordered_and_duplicated_serial_frames_are_no_frame_gaps(colony, wire):
    plan = FaultPlan(reorder=0.2, duplicate=0.1, seed=21)
    mock, link = colony(wire, faults=plan, config=LinkConfig(period_s=None, deadline_s=0.05, stale_after=1000))
    for _ in range(40):
        link.cycle(SPEEDS)
    quiesce(mock)
    assert mock.injected.reordered > 0 and mock.injected.duplicated > 0
    assert link.counters.frame_gaps == 0


# --- health and FAULT, end to end -------------------------------------------------------------


def test_a_robot_that_reports_a_motor_fault_is_never_driven_until_it_is_mended_and_enabled(colony, wire):
    mock, link = colony(wire)
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all())
    mock.inject_health(3, HealthFlags.MOTOR_FAULT)
    result = cycle_until(link, lambda r: r.status[2] is RobotStatus.FAULT)
    assert result.health[2] & HealthFlags.MOTOR_FAULT and link.counters.faults == 1
    assert link.counters.health_raised[HealthFlags.MOTOR_FAULT] == 1
    assert mock.robot_state(3).state is RobotState.FAULT
    for _ in range(5):  # the others drive on; robot 3 is sent stop and its wheels stay at zero
        result = link.cycle(SPEEDS)
        speeds = mock.applied_speeds_mm_s()
        assert not speeds[2].any() and speeds[[0, 1, 3]].all() and result.status[2] is RobotStatus.FAULT
    link.enable([3])  # the fault is still there: the Release leaves it in FAULT, the report says so
    result = cycle_until(link, lambda r: r.status[2] is RobotStatus.FAULT and link.counters.faults == 2)
    assert not mock.applied_speeds_mm_s()[2].any() and result.sensor_status[2] & SensorStatus.FAULT
    mock.inject_health(3, HealthFlags(0))
    for _ in range(3):
        link.cycle(SPEEDS)
    assert not mock.applied_speeds_mm_s()[2].any() and link.status[3] is RobotStatus.FAULT  # mended, not enabled
    link.enable([3])
    cycle_until(link, lambda r: mock.applied_speeds_mm_s()[2].all() and r.status[2] is RobotStatus.ENABLED)
    assert mock.robot_state(3).state is RobotState.RUNNING and link.counters.faults == 2


@pytest.mark.parametrize("wire", ["can", "serial_per_robot"])  # two wires of the four: the flags are wire-blind
@pytest.mark.parametrize("flag", [HealthFlags.SENSOR_FAULT, HealthFlags.LOW_BATTERY, HealthFlags.BUS_ERROR])
def test_warnings_are_reported_and_counted_while_the_robot_is_driven_on(colony, wire, flag):
    mock, link = colony(wire)
    cycle_until(link, lambda r: mock.applied_speeds_mm_s().all())
    mock.inject_health(5, flag)
    result = cycle_until(link, lambda r: r.health[4] & flag)
    assert link.counters.health_raised[flag] == 1 and link.counters.faults == 0
    assert sum(link.counters.health_raised.values()) == 1 and mock.injected.health == 1
    for _ in range(3):
        result = link.cycle(SPEEDS)
    assert mock.applied_speeds_mm_s()[4].all() and result.status[4] is RobotStatus.ENABLED
    assert bool(result.sensor_status[4] & SensorStatus.SENSOR_FAULT) == (flag is HealthFlags.SENSOR_FAULT)
    assert not result.health[[0, 1, 2, 3, 5, 6, 7]].any()


def test_a_fault_planned_at_a_time_reaches_the_host(colony, wire):
    plan = FaultPlan(health=((2, 0.3, HealthFlags.MOTOR_FAULT | HealthFlags.LOW_BATTERY),))
    mock, link = colony(wire, faults=plan)
    result = cycle_until(link, lambda r: r.status[1] is RobotStatus.FAULT, limit=2000)
    assert result.health[1] == HealthFlags.MOTOR_FAULT | HealthFlags.LOW_BATTERY
    assert mock.injected.health == 1 and link.counters.faults == 1


def test_a_robot_in_fault_after_a_reboot_is_never_driven_by_enable(colony, wire):
    mock, link = colony(wire)
    mock.inject_health(2, HealthFlags.MOTOR_FAULT)
    mock.reboot(2)
    cycle_until(link, lambda r: r.status[1] in (RobotStatus.REBOOTED, RobotStatus.FAULT) and link.counters.reboots)
    link.enable([2])
    result = cycle_until(link, lambda r: r.status[1] is RobotStatus.FAULT)
    for _ in range(3):
        result = link.cycle(SPEEDS)
        assert not mock.applied_speeds_mm_s()[1].any()
    assert result.status[1] is RobotStatus.FAULT and mock.robot_state(2).state is RobotState.FAULT



class _StallingTransport(CanTransport):
    """A CAN transport whose receive thread stalls once, as a starved thread on a busy machine does."""

    stall_s = 0.0
    stalling = threading.Event()

    def _recv(self, timeout_s):
        if self.stall_s:
            stall, self.stall_s = self.stall_s, 0.0
            self.stalling.set()
            time.sleep(stall)
        return super()._recv(timeout_s)


def test_reports_that_came_by_the_deadline_count_though_the_receive_thread_took_them_late():
    channel = unique_channel()
    mock = MockColony(ConstantPhysics(), watchdog_s=5.0)
    mock.serve_can(channel)
    transport = _StallingTransport(interface="virtual", channel=channel)
    transport.stalling = threading.Event()
    with Link(transport, LinkConfig(period_s=None, deadline_s=1.0)) as link, mock:
        link.start()
        assert cycle_until(link, lambda r: r.fresh.all()).fresh.all()
        transport.stall_s = 1.2
        assert transport.stalling.wait(5.0)
        result = link.cycle(SPEEDS)  # the robots answer at once; the link reads them 1.2 s later
        assert result.elapsed_s >= 1.0 and result.fresh.all()
        assert link.counters.late_reports == 0
