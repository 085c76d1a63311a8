"""Hypothesis strategies that draw valid messages of every kind."""

from __future__ import annotations

from hypothesis import settings, strategies as st

from firmware_protocol import (
    Message,
    decode_payload,
    encode_payload,
    RANGE_MAX_MM,
    Command,
    CommandFlags,
    EmergencyStop,
    HealthFlags,
    Heartbeat,
    Odometry,
    RobotState,
    SensorHigh,
    SensorLow,
    SensorReport,
    SensorStatus,
    StopReason,
)
from firmware_protocol.wire.messages import (
    Identity, ReceiveCounters, Release, SafetyCounters, SecureCommand, SecureRelease, Status,
)
from firmware_protocol.wire.vocabulary import LatchReason

__all__ = ["PROPERTY", "robot_ids", "messages", "sensor_reports", "on_the_wire"]

PROPERTY = settings(max_examples=60, deadline=None)
"""Settings of the protocol property tests: bounded examples, no deadline."""

robot_ids = st.integers(1, 8)
seqs = st.integers(0, 0xFFFF)


def _floats(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


def _masks(count: int) -> st.SearchStrategy[tuple[int, int]]:
    return st.tuples(st.integers(0, (1 << count) - 1), st.integers(0, (1 << count) - 1)).map(
        lambda pair: (pair[0], pair[1] & ~pair[0])
    )


def _ranges(count: int) -> st.SearchStrategy[list[float]]:
    return st.lists(_floats(0.0, RANGE_MAX_MM), min_size=count, max_size=count)


def _flags(kind: type) -> st.SearchStrategy:
    members = list(kind)
    return st.lists(st.sampled_from(members), unique=True).map(lambda chosen: kind(sum(int(m) for m in chosen)))


sensor_reports = st.builds(
    lambda robot, seq, ranges, status, masks: SensorReport(robot, seq, ranges, status, *masks),
    robot_ids, seqs, _ranges(7), _flags(SensorStatus), _masks(7),
)

messages = st.one_of(
    st.builds(EmergencyStop, st.integers(0, 255)),
    st.builds(
        Command, robot_ids, seqs,
        st.tuples(_floats(-32768.0, 32767.0), _floats(-32768.0, 32767.0)), _flags(CommandFlags),
    ),
    st.builds(lambda r, s, v, m: SensorLow(r, s, v, *m), robot_ids, seqs, _ranges(4), _masks(4)),
    st.builds(
        lambda r, s, v, f, m: SensorHigh(r, s, v, f, *m), robot_ids, seqs, _ranges(3), _flags(SensorStatus), _masks(3),
    ),
    sensor_reports,
    st.builds(Odometry, robot_ids, seqs, st.tuples(_floats(-2.0**23, 2.0**23 - 1), _floats(-2.0**23, 2.0**23 - 1))),
    st.builds(
        Heartbeat, robot_ids, st.sampled_from(list(RobotState)), _flags(HealthFlags), seqs, seqs,
        st.integers(0, 255), seqs,
    ),
    st.builds(Release, robot_ids, seqs, seqs, seqs),
    st.builds(
        Status, robot_ids, seqs, seqs, st.sampled_from(list(LatchReason)), st.integers(0, 15), st.integers(0, 255),
        st.integers(0, 255),
    ),
    st.builds(ReceiveCounters, robot_ids, seqs, seqs, seqs, seqs),
    st.builds(SafetyCounters, robot_ids, seqs, seqs, seqs, st.integers(0, 255), st.integers(0, 255)),
    st.builds(Identity, robot_ids, st.integers(0, 2**32 - 1), st.integers(0, 2**24 - 1), st.integers(0, 255)),
    st.builds(
        SecureCommand, robot_ids, seqs, st.tuples(_floats(-32768.0, 32767.0), _floats(-32768.0, 32767.0)),
        _flags(CommandFlags), st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1),
    ),
    st.builds(SecureRelease, robot_ids, seqs, seqs, seqs, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)),
)


def on_the_wire(message: Message) -> Message:
    """Return ``message`` as its receiver decodes it: physical values rounded to wire units."""
    return decode_payload(message.kind, message.robot_id, encode_payload(message))
