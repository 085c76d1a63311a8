"""The Python firmware as a sans-IO state machine over wire units: boot latch, Release, freshness, limits, emission."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from firmware_protocol.mock import CanFrame, MockRobotFirmware, RobotFirmware
from firmware_protocol.wire.can_codec import decode_can, encode_can
from firmware_protocol.wire.messages import (
    Command, EmergencyStop, Heartbeat, Identity, Odometry, ReceiveCounters, Release, SafetyCounters, SensorHigh,
    SensorLow, Status,
)
from firmware_protocol.wire.vocabulary import CommandFlags, HealthFlags, LatchReason, RobotState

RANGES = np.array([100, 200, 300, 400, 500, 600, 700], np.float32)
TRAVEL = np.zeros(2)
ENABLE = CommandFlags.ENABLE


def decoded(units):
    return [decode_can(u.arbitration_id, u.data, is_fd=u.fd) for u in units]


def send(fw, message, now):
    return decoded(fw.receive(CanFrame(*encode_can(message)), now, RANGES, TRAVEL))


def booted(**settings):
    fw = MockRobotFirmware(3, seed=1, **settings)
    return fw, decoded(fw.boot(0.0, TRAVEL))


def release(fw, first_seq, now):
    return send(fw, Release(3, fw.boot_id, fw.session, first_seq), now)


def test_it_is_a_robot_firmware_and_its_hello_is_heartbeat_status_identity_counters():
    fw, out = booted(build_id=77)
    assert isinstance(fw, RobotFirmware)
    assert [type(m) for m in out] == [Heartbeat, Status, Identity, ReceiveCounters, SafetyCounters]
    assert out[0].state is RobotState.BOOT and out[1].latch_reason is LatchReason.BOOT
    assert out[1].boot_id == fw.boot_id and out[1].session == fw.session and out[2].build_id == 77
    assert fw.state is RobotState.STOPPED and not fw.speed_mm_s.any()


def test_after_boot_only_a_release_with_the_current_boot_and_session_frees_it():
    fw, _ = booted()
    send(fw, Command(3, 1, (100.0, 100.0), ENABLE), 0.01)
    assert not fw.speed_mm_s.any()  # plain ENABLE: taken, not obeyed
    out = send(fw, Release(3, fw.boot_id, (fw.session + 1) & 0xFFFF, 2), 0.02)
    assert [type(m) for m in out] == [Status] and out[0].latch_reason is LatchReason.BOOT
    assert fw.counters.stale_releases == 1
    out = release(fw, 5, 0.03)
    assert out[0].latch_reason is LatchReason.NONE and fw.state is RobotState.IDLE
    send(fw, Command(3, 5, (100.0, 100.0), ENABLE), 0.2)
    assert fw.speed_mm_s.tolist() == [100.0, 100.0] and fw.last_command_seq == 5


def test_a_latch_from_released_bumps_the_session_and_an_old_release_is_stale():
    fw, _ = booted()
    release(fw, 1, 0.01)
    old = Release(3, fw.boot_id, fw.session, 1)
    session = fw.session
    out = send(fw, EmergencyStop(), 0.02)
    assert [type(m) for m in out][:3] == [Heartbeat, Status, Identity]
    assert fw.session == (session + 1) & 0xFFFF and fw.latch_reason is LatchReason.EMERGENCY_STOP
    send(fw, EmergencyStop(), 0.03)  # already latched: the session stays
    assert fw.session == (session + 1) & 0xFFFF
    send(fw, old, 0.04)
    assert fw.latched and fw.counters.stale_releases == 1


@pytest.mark.parametrize("seq, fresh", [(10, False), (9, False), (11, True), (10 + 32767, True), (10 + 32768, False)])
def test_command_freshness_is_modulo_2_16(seq, fresh):
    fw, _ = booted()
    release(fw, 11, 0.01)  # newest = 10
    out = send(fw, Command(3, seq & 0xFFFF, (0.0, 0.0), CommandFlags(0)), 0.02)
    assert bool(out) is fresh and fw.counters.stale_commands == (not fresh)


def test_stop_flag_latches_host_stop_and_no_enable_idles_at_once():
    fw, _ = booted()
    release(fw, 1, 0.0)
    send(fw, Command(3, 1, (200.0, 200.0), ENABLE), 0.1)
    send(fw, Command(3, 2, (200.0, 200.0), CommandFlags(0)), 0.101)
    assert fw.state is RobotState.IDLE and not fw.speed_mm_s.any()  # braking is never ramped
    send(fw, Command(3, 3, (0.0, 0.0), CommandFlags.STOP | ENABLE), 0.102)
    assert fw.latch_reason is LatchReason.HOST_STOP and fw.latched


def test_speeds_are_clamped_to_the_limit_and_counted():
    fw, _ = booted(max_speed_mm_s=150)
    release(fw, 1, 0.0)
    send(fw, Command(3, 1, (30000.0, -30000.0), ENABLE), 1.0)
    assert fw.speed_mm_s.tolist() == [150.0, -150.0] and fw.counters.speed_clamps == 1


def test_the_watchdog_latches_and_counts():
    fw, _ = booted(watchdog_s=0.1, heartbeat_s=1.0)
    release(fw, 1, 0.0)
    send(fw, Command(3, 1, (100.0, 100.0), ENABLE), 0.5)
    assert fw.next_event_s() == pytest.approx(0.601)
    out = decoded(fw.tick(0.601, TRAVEL))
    assert fw.latch_reason is LatchReason.WATCHDOG and HealthFlags.WATCHDOG_TRIPPED in fw.errors
    assert Status in [type(m) for m in out] and fw.counters.watchdog_trips == 1 and not fw.speed_mm_s.any()


def test_the_stop_input_latches_and_refuses_releases_while_active():
    fw, _ = booted()
    release(fw, 1, 0.0)
    fw.stop_input = True
    fw.tick(0.01, TRAVEL)
    assert fw.latch_reason is LatchReason.STOP_INPUT
    release(fw, 2, 0.02)
    assert fw.latched and fw.counters.stale_releases == 0
    fw.stop_input = False
    release(fw, 2, 0.03)
    assert not fw.latched


def test_a_motor_fault_holds_fault_until_a_release_finds_it_gone():
    fw, _ = booted()
    release(fw, 1, 0.0)
    fw.hardware = HealthFlags.MOTOR_FAULT
    fw.tick(0.01, TRAVEL)
    assert fw.state is RobotState.FAULT and fw.latch_reason is LatchReason.MOTOR_FAULT
    release(fw, 2, 0.02)
    assert fw.state is RobotState.FAULT
    fw.hardware = HealthFlags(0)
    release(fw, 2, 0.03)
    assert fw.state is RobotState.IDLE


def test_status_identity_and_counters_every_status_every_heartbeats_while_released():
    fw, _ = booted(status_every=3, heartbeat_s=0.1, watchdog_s=5.0)
    release(fw, 1, 0.0)
    kinds = []
    for k in range(1, 7):
        kinds.append(tuple(type(m).__name__ for m in decoded(fw.tick(0.1 * k + 1e-4, TRAVEL))))
    full = ("Heartbeat", "Status", "Identity", "ReceiveCounters", "SafetyCounters")
    assert kinds.count(full) == 2 and kinds.count(("Heartbeat",)) == 4


def test_classic_can_halves_the_report_and_refuses_require_auth():
    fw, _ = booted()
    out = send(fw, Command(3, 1, (0.0, 0.0), CommandFlags(0)), 0.01)
    assert [type(m) for m in out][:2] == [SensorLow, SensorHigh]
    with pytest.raises(ValueError, match="CAN FD or serial"):
        MockRobotFirmware(3, auth_key=bytes(range(16)), require_auth=True, wire="can")
    with pytest.raises(ValueError, match="all zeros is no key"):
        MockRobotFirmware(3, auth_key=bytes(16))


def test_a_command_is_answered_by_its_report_then_its_odometry():
    # The host takes a seq's odometry without that seq's report as the report lost (LinkSession.owed);
    # the C firmware answers alike (test_firmwares_agree).
    fw, _ = booted()
    out = send(fw, Command(3, 1, (0.0, 0.0), CommandFlags(0)), 0.01)
    replies = [m for m in out if type(m) in (SensorLow, SensorHigh, Odometry)]
    assert [type(m) for m in replies] == [SensorLow, SensorHigh, Odometry] and {m.seq for m in replies} == {1}


@pytest.mark.parametrize("name, value", [("max_speed_mm_s", 0), ("ramp_mm_s_per_ms", 1 << 15), ("status_every", 256),
                                         ("watchdog_s", 66.0), ("odometry_every", 0), ("build_id", 1 << 24)])
def test_settings_out_of_the_shared_bounds_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=rf"^MockRobotFirmware\.{name} must"):
        MockRobotFirmware(3, **{name: value})


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 40), st.booleans(), st.integers(-1000, 1000), st.integers(-1000, 1000),
                          st.sampled_from([ENABLE, CommandFlags(0), ENABLE, ENABLE])), min_size=1, max_size=60))
def test_arbitrary_command_sequences_never_exceed_the_limit_or_the_ramp(steps):
    ramp, limit = 5, 300
    fw = MockRobotFirmware(3, seed=2, ramp_mm_s_per_ms=ramp, max_speed_mm_s=limit, watchdog_s=0.05)
    fw.boot(0.0, TRAVEL)
    release(fw, 1, 0.0)
    now_ms, seq = 0, 1
    previous, previous_ms = fw.speed_mm_s, 0
    for gap_ms, is_command, left, right, flags in steps:
        now_ms += gap_ms
        if is_command:
            send(fw, Command(3, seq, (float(left), float(right)), flags), now_ms / 1000)
            seq += 1
            if fw.latched:
                release(fw, seq, now_ms / 1000)
        else:
            fw.tick(now_ms / 1000, TRAVEL)
        applied = fw.speed_mm_s
        assert np.abs(applied).max() <= limit
        if (applied != previous).any():
            braked = not applied.any()
            assert braked or np.abs(applied - previous).max() <= ramp * (now_ms - previous_ms), (previous, applied)
            previous, previous_ms = applied, now_ms


def test_the_next_event_is_the_heartbeat_the_watchdog_or_one_ms_ahead_while_ramping():
    fw = MockRobotFirmware(3, seed=1, watchdog_s=0.1, heartbeat_s=1.0)
    assert fw.next_event_s() == float("inf")  # not booted: nothing to do
    fw.boot(0.0, TRAVEL)
    assert fw.next_event_s() == pytest.approx(1.0)  # latched: only the heartbeat
    release(fw, 1, 0.0)
    send(fw, Command(3, 1, (100.0, 100.0), ENABLE), 0.5)
    assert fw.speed_mm_s.tolist() == [100.0, 100.0]
    assert fw.next_event_s() == pytest.approx(0.601)  # running: the watchdog first
    send(fw, Command(3, 2, (-100.0, -100.0), ENABLE), 0.501)  # 1 ms of ramp: 20 mm/s of the 200
    assert fw.speed_mm_s.tolist() == [80.0, 80.0]
    assert fw.next_event_s() == pytest.approx(0.502)  # ramping: every millisecond
    fw.tick(0.502, TRAVEL)
    assert fw.speed_mm_s.tolist() == [60.0, 60.0]
