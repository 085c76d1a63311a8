"""The host's safety rules without threads or a bus: limits, Release, trust, emergency stop, diagnostics, signing."""

import numpy as np
import pytest

from firmware_protocol import (
    Command, CommandFlags, DuplicateRobotError, HealthFlags, EmergencyStop, Heartbeat, Identity, LatchReason, LinkConfig,
    LinkError, LinkSession, Odometry, ReceiveCounters, Release, RobotState, RobotStatus, SafetyCounters,
    SecureCommand, SecureRelease, SensorReport, SensorStatus, Status, StopReason, encode_can, decode_can,
)
from firmware_protocol.errors import DecodeError
from firmware_protocol.wire.auth import verify
from firmware_protocol.wire.schema import PROTOCOL_VERSION, can_id
from firmware_protocol.wire.vocabulary import MessageKind
from robot_double import RANGES, RobotDouble, cycle, started_colony

IDS = (1, 2, 3)
KEY = bytes(range(16))


def colony(config=None, **robot_kw):
    config = config or LinkConfig(robot_ids=IDS)
    session = LinkSession(config)
    robots = {robot_id: RobotDouble(robot_id, **robot_kw) for robot_id in config.robot_ids}
    started_colony(session, robots)
    return session, robots


def commands_of(messages):
    return [m for m in messages if type(m) in (Command, SecureCommand)]


def driven_everywhere(messages, result):
    return result.status == (RobotStatus.ENABLED,) * len(IDS) and all(
        CommandFlags.ENABLE in c.flags for c in commands_of(messages)
    )


# --- limits --------------------------------------------------------------------------------


def test_the_host_never_sends_beyond_the_speed_limit_nor_the_ramp_and_counts_its_cuts():
    rng = np.random.default_rng(23)
    session, robots = colony(LinkConfig(robot_ids=IDS, max_speed_mm_s=300, ramp_mm_s_per_ms=20))
    previous = np.zeros((3, 2))
    cuts = 0
    for k in range(200):
        wanted = rng.uniform(-30000, 30000, (3, 2)) if k % 3 else rng.uniform(-350, 350, (3, 2))
        messages, _ = cycle(session, robots, 1.0 + 0.02 * k, speeds=wanted)
        sent = np.array([c.speed_mm_s for c in commands_of(messages)], float)
        assert np.abs(sent).max() <= 300
        assert np.abs(sent - previous).max() <= 20 * 20  # 20 mm/s per ms over a 20 ms period
        cuts += int((np.rint(wanted) != sent).any(axis=1).sum())
        previous = sent
    assert session.counters({}, 0).speed_limited == cuts > 100
    assert max(abs(robot.speed).max() for robot in robots.values()) == 300  # the limit is reached, not undershot


def test_a_robot_not_driven_gets_zero_at_once_and_ramps_up_from_zero_when_released_again():
    session, robots = colony()
    for k in range(3):
        cycle(session, robots, 1.0 + 0.02 * k, speeds=np.full((3, 2), 300.0))
    session.records[2].status = RobotStatus.STOPPED  # e.g. it reported its motors off
    messages, _ = cycle(session, robots, 1.06, speeds=np.full((3, 2), 300.0))
    assert commands_of(messages)[1].flags == CommandFlags.STOP and not commands_of(messages)[1].speed_mm_s.any()
    session.enable([2])
    messages, _ = cycle(session, robots, 1.08, speeds=np.full((3, 2), 300.0))
    assert commands_of(messages)[1].speed_mm_s.tolist() == [300.0, 300.0]  # first from 0: one period's ramp 400


def test_a_robot_not_yet_released_is_commanded_from_zero_every_cycle():
    session, robots = colony(LinkConfig(robot_ids=IDS, ramp_mm_s_per_ms=5))  # 100 mm/s per 20 ms cycle
    robots[2].stop_input = True  # its stop button is pressed: every Release is refused
    sent = []
    for k in range(4):
        messages, _ = cycle(session, robots, 1.0 + 0.02 * k, speeds=np.full((3, 2), 300.0))
        sent.append([c.speed_mm_s[0] for c in commands_of(messages)])
    assert [row[0] for row in sent] == [100, 200, 300, 300]  # released at once: ramps up
    assert [row[1] for row in sent] == [100] * 4  # wheels at zero: never more than one step from zero
    assert robots[2].latched and session.records[2].releasing


def test_unthrottled_the_ramp_follows_the_measured_time_between_cycles():
    session, robots = colony(LinkConfig(robot_ids=IDS, period_s=None, ramp_mm_s_per_ms=1))
    cycle(session, robots, 1.0, speeds=np.zeros((3, 2)))
    messages, _ = cycle(session, robots, 1.010, speeds=np.full((3, 2), 200.0))
    assert commands_of(messages)[0].speed_mm_s.tolist() == [10.0, 10.0]
    messages, _ = cycle(session, robots, 1.015, speeds=np.full((3, 2), -200.0))
    assert commands_of(messages)[0].speed_mm_s.tolist() == [5.0, 5.0]


# --- release ---------------------------------------------------------------------------------


def test_enable_releases_with_the_newest_status_and_an_old_release_does_not_free_a_new_latch():
    session, robots = colony()
    messages, result = cycle(session, robots, 1.0)
    releases = [m for m in messages if type(m) is Release]
    assert [(r.robot_id, r.boot_id, r.session, r.first_seq) for r in releases] == [(i, 7, 100, 0) for i in IDS]
    assert all(robot.releases_taken == 1 and not robot.latched for robot in robots.values())
    messages, result = cycle(session, robots, 1.02)
    assert not any(type(m) is Release for m in messages) and driven_everywhere(messages, result)
    session.stop_messages()  # every robot latches: session 101
    for message in session.stop_messages():
        for robot in robots.values():
            for answer in robot.take(message):
                session.receive(answer, 1.03)
    for old in releases:  # replayed: the session moved on
        robots[old.robot_id].take(old)
    assert all(robot.latched for robot in robots.values())
    session.enable()
    messages, result = cycle(session, robots, 1.06)
    assert {m.session for m in messages if type(m) is Release} == {101}
    assert all(not robot.latched for robot in robots.values())


# --- trust -------------------------------------------------------------------------------------


def recorded(robots, session, cycles):
    """Run ``cycles`` cycles with heartbeats every 5th; return every frame the robots sent besides reports."""
    frames = [message for robot in robots.values() for message in robot.hello()]
    for k in range(cycles):
        extra = []
        if k % 5 == 4:
            extra = [message for robot in robots.values() for message in (robot.heartbeat(), robot.status())]
        frames += extra
        cycle(session, robots, 1.0 + 0.02 * k, between=extra)
    return frames


def test_replayed_heartbeats_and_statuses_interleaved_leave_every_robot_driven_in_every_cycle():
    rng = np.random.default_rng(5)
    session, robots = colony()
    old = recorded(robots, session, 40)  # includes the BOOT hellos and heartbeats of every state since
    old += [m for r in IDS for m in RobotDouble(r, boot_id=99, session=3).hello()[:2]]  # an earlier boot's
    # ... and its later beats, recorded under a host that counted from seq 0 too: this host sent seq 5
    # lately, but the robots have taken newer commands since, so no reboot is believed.
    old += [Heartbeat(r, RobotState.RUNNING, last_command_seq=5, boot_id=98) for r in IDS]
    # ... and this boot's from a trip and a fault it had early on (recorded at seq 3 and 4):
    old += [Heartbeat(r, RobotState.STOPPED, HealthFlags.WATCHDOG_TRIPPED, last_command_seq=3, boot_id=7) for r in IDS]
    old += [Heartbeat(r, RobotState.FAULT, HealthFlags.MOTOR_FAULT, last_command_seq=4, boot_id=7) for r in IDS]
    driven = 0
    for k in range(90):
        live = [m for robot in robots.values() for m in (robot.heartbeat(), robot.status())] if k % 5 == 4 else []
        replays = [old[i] for i in rng.integers(0, len(old), 6)]
        messages, result = cycle(session, robots, 2.0 + 0.02 * k, between=replays + live)
        driven += driven_everywhere(messages, result)
    counters = session.counters({}, 0)
    assert driven == 90
    assert counters.reboots == 0 and counters.replayed_heartbeats > 100 and counters.replayed_statuses > 0


def random_frames(rng, ids, count):
    """Random 8-byte payloads on ``ids`` (CAN identifiers), kept where they decode."""
    frames = []
    for arbitration_id in rng.choice(ids, count):
        try:
            frames.append(decode_can(int(arbitration_id), rng.bytes(8)))
        except DecodeError:
            pass
    return frames


@pytest.mark.parametrize("where", ["heartbeat ids", "every robot id", "random ids"])
def test_random_payloads_leave_healthy_robots_driven(where):
    rng = np.random.default_rng(17)
    session, robots = colony()
    cycle(session, robots, 1.0)
    if where == "heartbeat ids":
        ids = [can_id(MessageKind.HEARTBEAT, r) for r in IDS]
    elif where == "every robot id":
        ids = [can_id(kind, r) for kind in MessageKind if kind != MessageKind.EMERGENCY_STOP for r in IDS]
    else:
        ids = list(range(1, 0x800))  # 0x000 is the emergency stop: the robots latch for real on it
    driven = 0
    for k in range(90):
        live = [m for robot in robots.values() for m in (robot.heartbeat(), robot.status())] if k % 5 == 4 else []
        messages, result = cycle(session, robots, 1.02 + 0.02 * k, between=random_frames(rng, ids, 40) + live)
        driven += driven_everywhere(messages, result)
    assert driven == 90 and session.counters({}, 0).reboots == 0


def test_a_reboot_is_believed_on_its_first_heartbeat_carrying_a_seq_this_host_sent():
    session, robots = colony()
    cycle(session, robots, 1.0)
    robots[2] = RobotDouble(2, boot_id=8, session=40)  # reset: a new boot, latched
    for message in robots[2].hello():
        session.receive(message, 1.01)
    counters = session.counters({}, 0)
    assert (counters.suspected_reboots, counters.reboots) == (1, 0)
    messages, result = cycle(session, robots, 1.02)  # its report says motors off: stopped already
    assert result.status[1] is RobotStatus.STOPPED
    session.receive(robots[2].heartbeat(), 1.03)  # took the host's command: evidence
    assert session.records[2].status is RobotStatus.REBOOTED and session.counters({}, 0).reboots == 1
    session.receive(robots[2].status(), 1.03)
    session.enable([2])
    messages, result = cycle(session, robots, 1.04)
    assert [(m.boot_id, m.session) for m in messages if type(m) is Release] == [(8, 40)]
    assert not robots[2].latched and result.status[1] is RobotStatus.ENABLED


def test_a_replayed_heartbeat_keeps_no_silent_robot_online():
    session, robots = colony(LinkConfig(robot_ids=IDS, offline_after_s=0.2))
    old = recorded(robots, session, 10)
    silent = robots.pop(3)
    for k in range(20):
        cycle(session, robots, 1.3 + 0.02 * k, between=[m for m in old if m.robot_id == 3])
    assert session.records[3].status is RobotStatus.OFFLINE and silent.latched is False


# --- emergency stop ------------------------------------------------------------------------------


def deliver(session, robots, messages, now, lose=()):
    for message in messages:
        for robot in robots.values():
            if robot.robot_id in lose:
                continue
            for answer in robot.take(message):
                session.receive(answer, now)


def test_an_emergency_stop_is_confirmed_by_each_robot_s_latched_status_and_names_the_silent_ones():
    session, robots = colony()
    for k in range(3):
        cycle(session, robots, 1.0 + 0.02 * k)
    first = session.stop_messages(StopReason.OPERATOR)
    assert type(first[0]) is EmergencyStop and first[0].reason is StopReason.OPERATOR
    assert all(c.flags == CommandFlags.STOP for c in first[1:])
    # A Status recorded while robot 1 was latched before its release (session 100) confirms nothing:
    session.receive(Status(1, 7, 100, LatchReason.BOOT), 1.07)
    assert session.stop_result().confirmed == ()
    deliver(session, robots, first, 1.07, lose=(3,))
    result = session.stop_result()
    assert (result.confirmed, result.unconfirmed) == ((1, 2), (3,))
    second = session.stop_messages(StopReason.OPERATOR)
    assert second[1].seq == (first[1].seq + 1) % 65536  # each round's stop commands are fresh
    deliver(session, robots, second, 1.09)
    assert session.stop_result().all_confirmed
    _, result = cycle(session, robots, 1.1)
    assert result.status == (RobotStatus.STOPPED,) * 3  # not driven until enable()
    assert session.counters({}, 0).emergency_stops == 2


def test_a_robot_latched_before_the_stop_confirms_with_its_unchanged_session():
    session, robots = colony()
    cycle(session, robots, 1.0)
    messages = session.stop_messages()
    deliver(session, robots, messages, 1.01)
    assert session.stop_result().all_confirmed
    session.enable([1])
    session.frames.begin_stop()  # a second stop while robots 2 and 3 stay latched
    session.receive(robots[2].status(), 1.02)
    assert session.stop_result().confirmed == (2,)


# --- diagnostics and duplicates ---------------------------------------------------------------


def test_counters_accumulate_wrapping_deltas_and_ignore_an_older_frame():
    session, _ = colony()
    for frames in (65530, 5, 3, 20):  # 3 is older than 5: late or replayed
        session.receive(ReceiveCounters(1, frames=frames, crc_failures=1), 1.0)
    session.receive(SafetyCounters(1, speed_clamps=2, unauthenticated=250), 1.0)
    session.receive(SafetyCounters(1, speed_clamps=2, unauthenticated=4), 1.0)  # 8 bits: 250 -> 4 is 10 more
    for trips in (6, 13, 2):  # 4 bits: 13 -> 2 is 5 more
        session.receive(Status(1, 7, 101, LatchReason.WATCHDOG, watchdog_trips=trips), 1.0)
    diagnostics = session.counters({}, 0).robots[1]
    assert (diagnostics.frames, diagnostics.crc_failures) == (65530 + 11 + 15, 1)
    assert (diagnostics.unauthenticated, diagnostics.speed_clamps) == (260, 2)
    assert (diagnostics.watchdog_trips, diagnostics.latch_reason, diagnostics.session) == (18, LatchReason.WATCHDOG, 101)
    assert (diagnostics.unique_id, diagnostics.build_id, diagnostics.protocol_version) == (0x1001, 5, PROTOCOL_VERSION)
    assert diagnostics.as_dict()["latch_reason"] == "WATCHDOG"


def test_two_unique_ids_on_one_robot_id_are_refused_naming_both():
    session = LinkSession(LinkConfig(robot_ids=IDS))
    for robot_id in IDS:
        for message in RobotDouble(robot_id).hello():
            session.receive(message, 0.0)
    session.receive(Identity(2, 0xBEEF, 5, PROTOCOL_VERSION), 0.0)
    with pytest.raises(DuplicateRobotError, match="robot id 2: unique ids 0x00001002 and 0x0000beef") as caught:
        session.check_hello()
    assert isinstance(caught.value, LinkError) and isinstance(caught.value, ValueError)
    assert (caught.value.robot_id, caught.value.unique_ids) == (2, (0x1002, 0xBEEF))


def test_a_second_unique_id_heard_twice_later_stops_driving_that_robot():
    session, robots = colony()
    cycle(session, robots, 1.0)
    session.receive(Identity(3, 0xBEEF, 5, PROTOCOL_VERSION), 1.01)  # once: a random frame may do that
    session.receive(Identity(3, 0xF00D, 5, PROTOCOL_VERSION - 1), 1.01)  # another protocol: junk
    assert session.records[3].status is RobotStatus.ENABLED
    session.receive(Identity(3, 0xBEEF, 5, PROTOCOL_VERSION), 1.05)
    messages, result = cycle(session, robots, 1.06)
    assert result.status[2] is RobotStatus.INCOMPATIBLE and commands_of(messages)[2].flags == CommandFlags.STOP
    assert session.counters({}, 0).duplicate_ids == 2
    with pytest.raises(DuplicateRobotError):
        session.enable([3])


# --- signing ----------------------------------------------------------------------------------


def test_with_a_key_every_command_and_release_is_signed_for_the_robot_s_boot_and_fresh():
    session, robots = colony(LinkConfig(robot_ids=IDS, auth_key=KEY, serial_baudrate=1_000_000), key=KEY)
    freshness = {robot_id: 0 for robot_id in IDS}
    for k in range(4):
        messages, result = cycle(session, robots, 1.0 + 0.02 * k)
        assert {type(m) for m in messages} <= {SecureCommand, SecureRelease}
        for message in messages:
            assert verify(message, KEY, 7) and message.freshness > freshness[message.robot_id]
            freshness[message.robot_id] = message.freshness
    assert driven_everywhere(messages, result)
    stop = session.stop_messages()
    assert type(stop[0]) is EmergencyStop and all(type(m) is SecureCommand for m in stop[1:])
    assert all(type(m) is SecureCommand for m in stop[1:])


def test_a_key_must_be_16_bytes():
    with pytest.raises(ValueError, match="auth_key must be None or 16 bytes"):
        LinkConfig(auth_key=b"short")
    assert "<key>" in repr(LinkConfig(auth_key=KEY)) and repr(KEY) not in repr(LinkConfig(auth_key=KEY))


def test_an_old_boot_s_heartbeat_with_a_seq_sent_lately_is_no_reboot_once_newer_reports_came():
    session, robots = colony()
    for k in range(3):  # seqs 0..2 answered by reports; no heartbeat since start
        cycle(session, robots, 1.0 + 0.02 * k)
    session.receive(Heartbeat(1, RobotState.RUNNING, last_command_seq=1, boot_id=98), 1.07)
    assert session.records[1].status is RobotStatus.ENABLED and session.counters({}, 0).replayed_heartbeats == 1
    session.receive(Heartbeat(1, RobotState.STOPPED, last_command_seq=2, boot_id=98), 1.07)  # as new as its reports
    assert session.records[1].status is RobotStatus.REBOOTED


def test_a_pause_of_the_host_keeps_heartbeating_robots_online():
    session, robots = colony(LinkConfig(robot_ids=IDS, offline_after_s=0.2))
    cycle(session, robots, 1.0)
    for k in range(5):  # no cycles for 0.5 s; the robots' heartbeats carry the host's newest seq
        for robot in robots.values():
            session.receive(robot.heartbeat(), 1.1 + 0.1 * k)
    _, result = cycle(session, robots, 1.52)
    assert result.status == (RobotStatus.ENABLED,) * 3
