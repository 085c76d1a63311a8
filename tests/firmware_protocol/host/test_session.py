"""The link's policy without threads or ports: cycles, reports, statuses and counters."""

import numpy as np
import pytest

from firmware_protocol import (
    SCHEMA_HASH,
    Command,
    CommandFlags,
    EmergencyStop,
    Heartbeat,
    HealthFlags,
    Identity,
    LatchReason,
    LinkConfig,
    LinkSession,
    Odometry,
    RobotState,
    RobotStatus,
    SensorReport,
    SensorStatus,
    Status,
    StopReason,
    VersionMismatchError,
)
from firmware_protocol.wire.sequence import SeqEvent

IDS = (1, 2, 3)
RANGES = np.arange(7, dtype=np.float32) * 10 + 100


def hello(robot_id, boot_id=7, state=RobotState.IDLE, errors=HealthFlags(0), **kw):
    return Heartbeat(robot_id, state, errors, boot_id=boot_id, **kw)


def beat(session, robot_id, boot_id=7, state=RobotState.IDLE, errors=HealthFlags(0), **kw):
    """A heartbeat as the robot sends it now: carrying the newest seq the host sent (fresh evidence)."""
    return hello(robot_id, boot_id, state, errors, last_command_seq=(session._next_seq - 1) % 65536, **kw)


def status(robot_id, boot_id=7, session=100, latch=LatchReason.BOOT):
    return Status(robot_id, boot_id, session, latch)


SENT = {}


def release_to(robot_id):
    return next(m for m in SENT["messages"] if m.robot_id == robot_id and type(m).__name__ == "Release")


def released(robot_id):
    """True when the last cycle sent ``robot_id`` a Release (of its believed boot and session) before its ENABLE command."""
    kinds = [(type(m).__name__, getattr(m, "flags", None)) for m in SENT["messages"] if m.robot_id == robot_id]
    return kinds == [("Release", None), ("Command", CommandFlags.ENABLE)]


def report(robot_id, seq, motors=True, ranges=RANGES, **kw):
    status = SensorStatus.MOTORS_ENABLED if motors else SensorStatus(0)
    return SensorReport(robot_id, seq, ranges, status, **kw)


def started(config=None):
    session = LinkSession(config or LinkConfig(robot_ids=IDS))
    for robot_id in IDS:
        session.receive(hello(robot_id, state=RobotState.BOOT), 0.99)
        session.receive(status(robot_id), 0.99)
        session.receive(Identity(robot_id, 0x1000 + robot_id, 5, 3), 0.99)
    session.check_hello()
    session.enable()
    return session


def open_cycle(session, speeds, now):
    seq, messages = session.open_cycle(speeds, now)
    SENT["messages"] = messages
    return seq, [m for m in messages if type(m) is Command]


def run_cycle(session, now, answer=IDS, speeds=None, **kw):
    seq, commands = open_cycle(session, np.full((len(IDS), 2), 50.0) if speeds is None else speeds, now)
    for robot_id in answer:
        session.receive(report(robot_id, seq, **kw), now)
    return commands, session.close_cycle(now + 0.001, started_s=now, late_s=0.0)


def test_a_complete_cycle_delivers_every_report_and_drives_with_a_release_first():
    session = started()
    commands, result = run_cycle(session, 1.0)
    assert all(released(robot_id) for robot_id in IDS)
    assert [(m.boot_id, m.session, m.first_seq) for m in SENT["messages"][::2]] == [(7, 100, 0)] * 3
    assert [c.flags for c in commands] == [CommandFlags.ENABLE] * 3
    assert result.fresh.all() and np.array_equal(result.ranges_mm[1], RANGES)
    assert result.status == (RobotStatus.ENABLED,) * 3
    commands, _ = run_cycle(session, 1.02)
    assert SENT["messages"] == commands and [c.flags for c in commands] == [CommandFlags.ENABLE] * 3
    assert session.counters({}, 0).reports_fresh == 6 and session.counters({}, 0).releases_sent == 3


def test_a_missing_report_is_nan_not_zero_and_counted():
    session = started()
    _, result = run_cycle(session, 1.0, answer=(1, 3))
    assert result.fresh.tolist() == [True, False, True]
    assert np.isnan(result.ranges_mm[1]).all() and not result.no_echo[1].any()
    counters = session.counters({}, 0)
    assert (counters.reports_missing, counters.deadline_misses) == (1, 1)


def test_stale_after_three_missed_cycles_and_back_on_a_fresh_report():
    session = started()
    run_cycle(session, 1.0)
    statuses = [run_cycle(session, 1.02 + k * 0.02, answer=(1, 3))[1].status[1] for k in range(3)]
    assert statuses == [RobotStatus.ENABLED, RobotStatus.ENABLED, RobotStatus.STALE]
    commands, result = run_cycle(session, 1.1)
    assert commands[1].flags & CommandFlags.ENABLE and result.status[1] is RobotStatus.ENABLED
    counters = session.counters({}, 0)
    assert counters.stale_cycles == 1 and counters.seq_gaps == 3


def test_late_reordered_and_duplicate_reports_are_counted_and_not_delivered():
    session = started()
    seq0, _ = open_cycle(session, np.zeros((3, 2)), 1.0)
    session.close_cycle(1.01, started_s=1.0, late_s=0.0)
    seq1, _ = open_cycle(session, np.zeros((3, 2)), 1.02)
    session.receive(report(1, seq1), 1.02)
    session.receive(report(1, seq1), 1.02)  # duplicate
    session.receive(report(1, seq0), 1.02)  # reordered and late
    session.receive(report(2, seq0), 1.02)  # late
    result = session.close_cycle(1.03, started_s=1.02, late_s=0.0)
    assert result.fresh.tolist() == [True, False, False]
    c = session.counters({}, 0)
    assert (c.duplicates, c.reordered, c.late_reports, c.reports_fresh) == (1, 1, 2, 1)


def test_classic_can_halves_are_assembled_and_a_repeated_half_is_a_duplicate():
    session = started()
    seq, _ = session.open_cycle(np.zeros((3, 2)), 1.0)
    low, high = report(2, seq).halves()
    assert not session.receive(low, 1.0)
    assert not session.receive(low, 1.0)
    session.receive(high, 1.0)
    result = session.close_cycle(1.01, started_s=1.0, late_s=0.0)
    assert result.fresh.tolist() == [False, True, False]
    assert session.counters({}, 0).duplicates == 1


def test_the_cycle_completes_when_the_last_report_arrives():
    session = started()
    seq, _ = session.open_cycle(np.zeros((3, 2)), 1.0)
    assert [session.receive(report(r, seq), 1.0) for r in IDS] == [False, False, True]


def test_sentinel_flags_are_delivered_as_masks():
    session = started()
    _, result = run_cycle(session, 1.0, no_echo=0b1, blocked=0b100)
    assert result.no_echo[0].tolist() == [True] + [False] * 6
    assert result.blocked[0, 2] and result.ranges_mm[0, 2] == 0.0 and result.ranges_mm[0, 0] == 4093.0


def test_a_new_boot_id_marks_the_robot_rebooted_and_it_gets_stop_until_enabled():
    session = started()
    run_cycle(session, 1.0)
    seq, _ = session.open_cycle(np.zeros((3, 2)), 1.02)
    session.receive(report(2, seq).halves()[0], 1.02)
    session.receive(hello(2, boot_id=8, state=RobotState.BOOT), 1.02)  # a first hello: suspected, no evidence yet
    session.receive(status(2, boot_id=8, session=555), 1.02)  # held for boot 8
    assert session.records[2].status is RobotStatus.ENABLED and session.counters({}, 0).suspected_reboots == 1
    session.receive(beat(session, 2, boot_id=8, state=RobotState.STOPPED), 1.025)  # took this host's command: believed
    assert session.assembler.waiting(2) == ()  # forgotten with the reboot
    session.close_cycle(1.03, started_s=1.02, late_s=0.0)
    commands, result = run_cycle(session, 1.04)
    assert result.status[1] is RobotStatus.REBOOTED
    assert commands[1].flags == CommandFlags.STOP and not commands[1].speed_mm_s.any()
    assert session.counters({}, 0).reboots == 1
    session.enable([2])
    commands, result = run_cycle(session, 1.06)
    assert released(2) and (release_to(2).boot_id, release_to(2).session) == (8, 555)
    assert result.status[1] is RobotStatus.ENABLED


def test_a_reboot_seen_only_in_a_periodic_heartbeat_is_driven_again_only_after_enable():
    session = started()
    run_cycle(session, 1.0)
    run_cycle(session, 1.02, motors=False)  # robot 2 reset, its BOOT heartbeat lost: motors off
    session.receive(beat(session, 2, boot_id=8, state=RobotState.STOPPED), 1.03)
    session.receive(status(2, boot_id=8, session=9), 1.03)
    for k in range(3):
        commands, result = run_cycle(session, 1.04 + 0.02 * k, motors=False)
        assert result.status[1] is RobotStatus.REBOOTED and commands[1].flags == CommandFlags.STOP
    session.enable([2])
    commands, _ = run_cycle(session, 1.2)
    assert released(2) and commands[1].flags == CommandFlags.ENABLE
    assert session.counters({}, 0).reboots == 1


def test_a_watchdog_heartbeat_stops_driving_and_the_old_flag_is_ignored_while_releasing():
    session = started()
    run_cycle(session, 1.0)
    tripped = beat(session, 3, state=RobotState.STOPPED, errors=HealthFlags.WATCHDOG_TRIPPED)
    session.receive(tripped, 1.01)
    commands, result = run_cycle(session, 1.02, answer=(1, 2))
    assert result.status[2] is RobotStatus.WATCHDOG and commands[2].flags == CommandFlags.STOP
    session.enable([3])
    session.receive(tripped, 1.03)  # sent before the release arrived
    seq, commands = open_cycle(session, np.zeros((3, 2)), 1.04)
    assert released(3)
    session.receive(report(3, seq, motors=True), 1.04)
    session.close_cycle(1.05, started_s=1.04, late_s=0.0)
    assert session.records[3].status is RobotStatus.ENABLED and not session.records[3].releasing
    session.receive(beat(session, 3, state=RobotState.STOPPED, errors=HealthFlags.WATCHDOG_TRIPPED), 1.06)  # a new trip
    assert session.records[3].status is RobotStatus.WATCHDOG
    assert session.counters({}, 0).watchdog_trips == 2


def test_silence_beyond_offline_after_makes_a_robot_offline():
    session = started(LinkConfig(robot_ids=IDS, offline_after_s=0.5))
    run_cycle(session, 1.0)
    commands, result = run_cycle(session, 1.45, answer=(1, 2))
    assert result.status[2] is RobotStatus.ENABLED and commands[2].flags == CommandFlags.ENABLE
    commands, result = run_cycle(session, 1.6, answer=(1, 2))
    assert result.status[2] is RobotStatus.OFFLINE and commands[2].flags == CommandFlags.STOP


def test_odometry_is_the_latest_travel_and_nan_before_any():
    session = started()
    _, result = run_cycle(session, 1.0)
    assert np.isnan(result.travel_mm).all()
    session.receive(Odometry(1, 0, (12.0, 13.0)), 1.01)
    _, result = run_cycle(session, 1.02)
    assert result.travel_mm[0].tolist() == [12.0, 13.0] and np.isnan(result.travel_mm[1:]).all()


def test_an_older_odometry_arriving_after_a_newer_one_is_ignored_and_counted():
    session = started()
    for k in range(12):
        run_cycle(session, 1.0 + 0.001 * k)  # seqs 0..11 sent
    session.receive(Odometry(1, 10, (50.0, 60.0)), 1.02)
    session.receive(Odometry(1, 9, (40.0, 45.0)), 1.021)  # delayed past its successor
    session.receive(Odometry(1, 10, (40.0, 45.0)), 1.022)  # a repeat of the newest
    _, result = run_cycle(session, 1.03)
    assert result.travel_mm[0].tolist() == [50.0, 60.0]
    assert session.counters({}, 0).stale_odometry == 2
    session.receive(Odometry(1, 11, (51.0, 61.0)), 1.03)
    session.receive(Odometry(1, 40000, (1.0, 1.0)), 1.031)  # answers no command this host sent: junk or a replay
    _, result = run_cycle(session, 1.04)
    assert result.travel_mm[0].tolist() == [51.0, 61.0] and session.counters({}, 0).stale_odometry == 3


def test_after_a_reboot_odometry_counts_from_its_first_seq_again():
    session = started(LinkConfig(robot_ids=IDS, first_seq=500))
    run_cycle(session, 0.995)
    session.receive(Odometry(2, 500, (900.0, 900.0)), 1.0)
    session.receive(beat(session, 2, boot_id=8, state=RobotState.STOPPED), 1.01)
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.02)
    session.receive(Odometry(2, seq, (1.0, 2.0)), 1.021)
    session.close_cycle(1.025, started_s=1.02, late_s=0.0)
    _, result = run_cycle(session, 1.03)
    assert result.travel_mm[1].tolist() == [1.0, 2.0] and session.counters({}, 0).stale_odometry == 0


def test_a_fault_heartbeat_stops_driving_and_only_a_report_after_the_release_re_admits():
    session = started()
    run_cycle(session, 1.0)
    session.receive(beat(session, 2, state=RobotState.FAULT, errors=HealthFlags.MOTOR_FAULT), 1.01)
    commands, result = run_cycle(session, 1.02, answer=(1, 3))
    assert result.status[1] is RobotStatus.FAULT and commands[1].flags == CommandFlags.STOP
    assert result.health[1] == HealthFlags.MOTOR_FAULT and session.counters({}, 0).faults == 1
    session.enable([2])
    # A heartbeat sent before the release reached the robot still says FAULT: ignored while releasing.
    session.receive(beat(session, 2, state=RobotState.FAULT, errors=HealthFlags.MOTOR_FAULT), 1.03)
    seq, commands = open_cycle(session, np.full((3, 2), 50.0), 1.04)
    assert released(2)
    session.receive(SensorReport(2, seq, RANGES, SensorStatus.FAULT), 1.041)  # the release did not take
    session.close_cycle(1.05, started_s=1.04, late_s=0.0)
    assert session.records[2].status is RobotStatus.FAULT and session.counters({}, 0).faults == 2
    session.enable([2])
    seq, _ = session.open_cycle(np.full((3, 2), 50.0), 1.06)
    session.receive(report(2, seq), 1.061)  # motors enabled, no FAULT: driven again
    result = session.close_cycle(1.07, started_s=1.06, late_s=0.0)
    assert result.status[1] is RobotStatus.ENABLED and not session.records[2].releasing


def test_a_fault_report_before_any_heartbeat_says_so_is_enough():
    session = started()
    run_cycle(session, 1.0)
    _, result = run_cycle(session, 1.02)  # confirmed: no longer releasing
    seq, _ = session.open_cycle(np.full((3, 2), 50.0), 1.04)
    session.receive(SensorReport(3, seq, RANGES, SensorStatus.FAULT), 1.041)
    result = session.close_cycle(1.05, started_s=1.04, late_s=0.0)
    assert result.status[2] is RobotStatus.FAULT


def test_health_flags_are_counted_when_they_appear_not_while_they_stay():
    session = started()
    for at, errors in enumerate([HealthFlags.LOW_BATTERY, HealthFlags.LOW_BATTERY, HealthFlags(0),
                                 HealthFlags.LOW_BATTERY | HealthFlags.BUS_ERROR]):
        run_cycle(session, 1.0 + at / 10)
        session.receive(beat(session, 1, errors=errors), 1.01 + at / 10)
    raised = session.counters({}, 0).health_raised
    assert raised[HealthFlags.LOW_BATTERY] == 2 and raised[HealthFlags.BUS_ERROR] == 1
    assert raised[HealthFlags.MOTOR_FAULT] == raised[HealthFlags.SENSOR_FAULT] == 0
    assert session.counters({}, 0).as_dict()["health_low_battery"] == 2


def test_a_bad_speed_raises_the_package_s_encode_error():
    from firmware_protocol import EncodeError, ProtocolError

    session = started()
    for speeds in (np.full((3, 2), np.nan), np.full((3, 2), 4e4), np.zeros((2, 2)), "fast"):
        with pytest.raises(EncodeError, match="speeds_mm_s") as caught:
            session.open_cycle(speeds, 1.0)
        assert isinstance(caught.value, ProtocolError) and isinstance(caught.value, ValueError)


def test_sequence_numbers_wrap():
    session = started(LinkConfig(robot_ids=IDS, first_seq=65534))
    seqs = [run_cycle(session, 1.0 + k * 0.02)[1].seq for k in range(4)]
    assert seqs == [65534, 65535, 0, 1]
    c = session.counters({}, 0)
    assert (c.reports_fresh, c.seq_gaps, c.reordered, c.duplicates) == (12, 0, 0, 0)


@pytest.mark.parametrize(
    "speeds", [np.zeros((2, 2)), np.zeros((3,)), np.full((3, 2), np.nan), np.full((3, 2), 40000.0), "fast"],
)
def test_bad_speeds_are_refused(speeds):
    with pytest.raises(ValueError, match="speeds_mm_s"):
        started().open_cycle(speeds, 1.0)


def test_an_incompatible_heartbeat_is_refused_naming_robot_and_hashes():
    session = LinkSession(LinkConfig(robot_ids=IDS))
    session.receive(hello(1), 0.0)
    session.receive(hello(2, schema_hash=SCHEMA_HASH ^ 0x1234), 0.0)
    with pytest.raises(VersionMismatchError, match=f"robot 2 has schema hash {SCHEMA_HASH ^ 0x1234:#06x}"):
        session.check_hello()
    assert session.missing_hello() == [3]


def test_stop_messages_broadcast_the_emergency_stop_first_then_stop_every_robot():
    messages = started().stop_messages()
    assert type(messages[0]) is EmergencyStop and messages[0].reason is StopReason.HOST_SHUTDOWN
    assert [m.robot_id for m in messages[1:]] == list(IDS)
    assert all(type(m) is Command and m.flags == CommandFlags.STOP for m in messages[1:])


def test_enable_refuses_robots_outside_the_colony():
    with pytest.raises(ValueError, match=r"robots \[9\]"):
        started().enable([9])


def test_another_hosts_commands_do_not_keep_a_silent_robot_online():
    session = started(LinkConfig(robot_ids=IDS, offline_after_s=0.5))
    run_cycle(session, 1.0)
    session.receive(Command(3, 99, (0.0, 0.0)), 1.55)
    _, result = run_cycle(session, 1.6, answer=(1, 2))
    assert result.status[2] is RobotStatus.OFFLINE


def test_only_a_report_answering_a_release_confirms_it():
    session = started()
    seq0, _ = session.open_cycle(np.zeros((3, 2)), 1.0)
    session.close_cycle(1.01, started_s=1.0, late_s=0.0)
    session.receive(report(1, seq0, motors=True), 1.02)  # late, but it answers the released command
    assert not session.records[1].releasing
    session.enable([1])
    seq1, _ = session.open_cycle(np.zeros((3, 2)), 1.04)
    session.receive(report(1, (seq1 - 5) % 65536, motors=True), 1.04)  # from before the new release
    assert session.records[1].releasing
    session.receive(report(1, seq1, motors=True), 1.04)
    assert not session.records[1].releasing


def test_after_a_silence_of_over_half_the_sequence_range_new_reports_are_fresh_not_reordered():
    session = started()
    for k in range(100):
        run_cycle(session, 1.0 + 0.001 * k)  # seqs 0..99
    now = 2.0
    for _ in range(40000 - 100):  # every robot silent, so OFFLINE
        session.open_cycle(np.zeros((3, 2)), now)
        session.close_cycle(now, started_s=now, late_s=0.0)
        now += 0.001
    session.enable([1, 3], now)  # robot 2 stays OFFLINE, sent stop, and still answers
    results = [run_cycle(session, now + 0.001 * k)[1] for k in range(200)]
    assert [r.seq for r in (results[0], results[-1])] == [40000, 40199]
    assert all(r.fresh.all() for r in results)
    assert results[-1].status == (RobotStatus.ENABLED, RobotStatus.OFFLINE, RobotStatus.ENABLED)
    c = session.counters({}, 0)
    assert (c.reordered, c.duplicates, c.late_reports, c.seq_gaps) == (0, 0, 0, 0)


def test_enable_restarts_the_report_sequence_tracker():
    session = started()
    record = session.records[2]
    for seq in range(100):
        record.reports.observe(seq)
    record.enable()
    events = {record.reports.observe(seq % 65536).event for seq in range(40000, 65536 + 200)}
    assert events == {SeqEvent.FIRST, SeqEvent.NEXT}


def test_an_emergency_stop_seen_on_the_bus_stops_driving_every_robot_until_enabled():
    session = started()
    run_cycle(session, 1.0)
    session.receive(EmergencyStop(), 1.01)  # an operator's or another host's
    commands, result = run_cycle(session, 1.02, motors=False)
    assert result.status == (RobotStatus.STOPPED,) * 3
    assert all(c.flags == CommandFlags.STOP and not c.speed_mm_s.any() for c in commands)
    session.enable()
    commands, result = run_cycle(session, 1.04)
    assert all(released(robot_id) for robot_id in IDS)
    assert result.status == (RobotStatus.ENABLED,) * 3


def test_a_driven_robot_reporting_its_motors_off_is_stopped_but_not_while_releasing():
    session = started()
    _, result = run_cycle(session, 1.0, motors=False)  # the release has not taken effect yet
    assert result.status == (RobotStatus.ENABLED,) * 3 and all(r.releasing for r in session.records.values())
    run_cycle(session, 1.02)  # confirmed
    seq, _ = session.open_cycle(np.zeros((3, 2)), 1.04)
    for robot_id in IDS:
        session.receive(report(robot_id, seq, motors=robot_id != 2), 1.04)
    result = session.close_cycle(1.05, started_s=1.04, late_s=0.0)
    assert result.status == (RobotStatus.ENABLED, RobotStatus.STOPPED, RobotStatus.ENABLED)
    commands, _ = run_cycle(session, 1.06)
    assert commands[1].flags == CommandFlags.STOP and commands[0].flags == CommandFlags.ENABLE
    # A watchdog trip reported afterwards is still a watchdog trip.
    session.receive(beat(session, 2, state=RobotState.STOPPED, errors=HealthFlags.WATCHDOG_TRIPPED), 1.07)
    assert session.records[2].status is RobotStatus.WATCHDOG and session.counters({}, 0).watchdog_trips == 1


def test_each_fresh_reports_status_bits_are_delivered():
    session = started()
    seq, _ = session.open_cycle(np.zeros((3, 2)), 1.0)
    stale = SensorStatus.MOTORS_ENABLED | SensorStatus.STALE
    session.receive(SensorReport(1, seq, RANGES, stale), 1.0)
    session.receive(report(2, seq), 1.0)
    result = session.close_cycle(1.01, started_s=1.0, late_s=0.0)
    assert result.sensor_status.dtype == np.uint8
    assert result.sensor_status.tolist() == [int(stale), int(SensorStatus.MOTORS_ENABLED), 0]  # robot 3: none


def offline(robot_id=3):
    """A started session in which ``robot_id`` went silent until it was OFFLINE (at t = 1.6 s)."""
    session = started(LinkConfig(robot_ids=IDS, offline_after_s=0.5))
    run_cycle(session, 1.0)
    others = tuple(i for i in IDS if i != robot_id)
    for robot_id_ in others:
        session.receive(beat(session, robot_id_), 1.55)
    _, result = run_cycle(session, 1.6, answer=others)
    assert result.status[IDS.index(robot_id)] is RobotStatus.OFFLINE
    return session


@pytest.mark.parametrize(
    ("heartbeat", "expected"),
    [
        (dict(state=RobotState.STOPPED, errors=HealthFlags.WATCHDOG_TRIPPED), RobotStatus.WATCHDOG),
        (dict(state=RobotState.IDLE), RobotStatus.REJOINED),
        (dict(state=RobotState.STOPPED), RobotStatus.STOPPED),  # latched by an emergency stop meanwhile
        (dict(boot_id=8, state=RobotState.STOPPED), RobotStatus.REBOOTED),
    ],
)
def test_an_offline_robot_heard_again_is_readmitted_as_its_heartbeat_says_and_driven_after_enable(heartbeat, expected):
    session = offline()
    session.receive(report(3, 40, motors=False), 1.7)  # a report alone carries no schema hash: no rejoin yet
    assert session.records[3].status is RobotStatus.OFFLINE
    heartbeat = beat(session, 3, **heartbeat)
    session.receive(heartbeat, 1.71)
    session.receive(status(3, heartbeat.boot_id, 300, LatchReason.WATCHDOG), 1.711)  # the robot's order
    commands, result = run_cycle(session, 1.72)
    assert result.status[2] is expected and commands[2].flags == CommandFlags.STOP  # not driven before enable()
    counters = session.counters({}, 0)
    assert counters.rejoins == 1
    assert counters.watchdog_trips == (expected is RobotStatus.WATCHDOG)
    assert counters.reboots == (expected is RobotStatus.REBOOTED)
    session.receive(heartbeat, 1.73)  # the next heartbeat is no second rejoin
    assert session.counters({}, 0).rejoins == 1
    session.enable([3], 1.74)
    commands, result = run_cycle(session, 1.75)
    assert released(3) and release_to(3).session == 300  # its newest believed Status
    assert result.status[2] is RobotStatus.ENABLED


def test_an_offline_robot_heard_again_with_another_schema_is_not_readmitted():
    session = offline()
    session.receive(beat(session, 3, boot_id=9, schema_hash=SCHEMA_HASH ^ 0x0101), 1.7)
    commands, result = run_cycle(session, 1.72)
    assert result.status[2] is RobotStatus.INCOMPATIBLE and commands[2].flags == CommandFlags.STOP
    assert session.counters({}, 0).rejoins == 0
    with pytest.raises(VersionMismatchError, match=f"robot 3 has schema hash {SCHEMA_HASH ^ 0x0101:#06x}"):
        session.enable([3])
    assert session.records[3].status is RobotStatus.INCOMPATIBLE


def test_odometry_of_a_suspected_reboot_is_not_read_against_the_old_boot():
    session = started()
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.0)
    session.receive(Odometry(2, seq, (900.0, 900.0)), 1.001)
    session.close_cycle(1.005, started_s=1.0, late_s=0.0)
    session.receive(hello(2, boot_id=8, state=RobotState.BOOT), 1.01)  # suspected: no evidence yet
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.02)
    session.receive(Odometry(2, seq, (0.0, 0.0)), 1.021)  # counts from the new boot
    result = session.close_cycle(1.025, started_s=1.02, late_s=0.0)
    assert result.travel_mm[1].tolist() == [900.0, 900.0] and session.counters({}, 0).stale_odometry == 1
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.04)
    session.receive(beat(session, 2, boot_id=8, state=RobotState.STOPPED), 1.041)  # confirmed
    result = session.close_cycle(1.045, started_s=1.04, late_s=0.0)
    assert result.status[1] is RobotStatus.REBOOTED and np.isnan(result.travel_mm[1]).all()
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.06)
    session.receive(Odometry(2, seq, (1.0, 2.0)), 1.061)
    assert session.close_cycle(1.065, started_s=1.06, late_s=0.0).travel_mm[1].tolist() == [1.0, 2.0]


def test_a_live_heartbeat_of_the_trusted_boot_ends_a_suspected_reboot():
    session = started()
    run_cycle(session, 1.0)
    session.receive(hello(2, boot_id=8, state=RobotState.BOOT), 1.01)  # a replayed or forged BOOT hello
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.02)
    session.receive(beat(session, 2), 1.021)  # boot 7 took this cycle's command: it still runs
    session.receive(Odometry(2, seq, (5.0, 6.0)), 1.022)
    result = session.close_cycle(1.025, started_s=1.02, late_s=0.0)
    assert result.travel_mm[1].tolist() == [5.0, 6.0] and result.status[1] is RobotStatus.ENABLED


def test_a_cycle_owes_the_reports_of_enabled_robots_until_they_or_their_odometry_come():
    session = started()  # 50 Hz: the deadline is 16 ms after the commands
    assert not session.owed  # no cycle open
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.0)
    assert session.owed
    session.receive(report(1, seq), 1.005)
    session.receive(Odometry(2, (seq - 1) % 65536, (1.0, 1.0)), 1.02)  # an older cycle's: no word on this one
    assert session.owed
    session.receive(Odometry(2, seq, (1.0, 1.0)), 1.02)  # sent after robot 2's report: that one was lost
    session.receive(report(3, seq), 1.03)  # after the deadline, but owed: taken, fresh
    assert not session.owed and not session.complete
    result = session.close_cycle(1.031, started_s=1.0, late_s=0.0)
    assert result.fresh.tolist() == [True, False, True] and np.array_equal(result.ranges_mm[2], RANGES)
    c = session.counters({}, 0)
    assert (c.reports_fresh, c.overtime_reports, c.late_reports, c.deadline_misses) == (2, 1, 0, 1)


def test_a_stale_or_stopped_robot_owes_no_report():
    session = started()
    run_cycle(session, 1.0)
    for k in range(3):
        run_cycle(session, 1.02 + k * 0.02, answer=(1, 3))
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.1)
    assert session.records[2].status is RobotStatus.STALE
    session.receive(report(1, seq), 1.1)
    assert session.owed  # robot 3's
    session.receive(report(3, seq), 1.1)
    assert not session.owed and not session.complete  # robot 2, stale, is not waited for
    session.close_cycle(1.11, started_s=1.1, late_s=0.0)
    seq, _ = open_cycle(session, np.zeros((3, 2)), 1.12)
    session.receive(report(1, seq), 1.12)
    assert session.owed
    session.receive(EmergencyStop(StopReason.OPERATOR), 1.12)  # an operator's: every driven robot STOPPED
    assert session.records[3].status is RobotStatus.STOPPED and not session.owed
