"""The Python firmware and the C firmware, fed the same wire units, count and answer alike.

Both sans-IO objects get one script (valid commands, stale ones, releases of the current and of
old sessions, corrupt frames, stops of every length and reason, ticks, health, the stop input,
ring drops); after every step their states, counters, speeds and replies must be equal. Boot ids
and sessions are random draws of each firmware, so they are compared relative to its own: a boot
id as the how-manieth one it used, a session as the steps since its boot's draw.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firmware_protocol.mock import CanFrame, MockRobotFirmware
from firmware_protocol.mock.c_firmware import CRobotFirmware
from firmware_protocol.wire.auth import secure_command, secure_release
from firmware_protocol.wire.can_codec import decode_can, encode_can
from firmware_protocol.wire.cobs import cobs_encode
from firmware_protocol.wire.crc import crc16, crc8
from firmware_protocol.wire.messages import Command, Release
from firmware_protocol.wire.schema import PROTOCOL_VERSION, can_id, checksum_input
from firmware_protocol.wire.serial_frame import decode_frame, encode_frame
from firmware_protocol.wire.vocabulary import CommandFlags, HealthFlags, MessageKind

pytestmark = pytest.mark.usefixtures("c_firmware_library")

ROBOT, OTHER = 3, 5
RANGES = np.array([100, 250, 4000, 5000, np.nan, -1, 0], np.float32)
KEY = bytes(range(1, 17))
SETTINGS = dict(watchdog_s=0.06, heartbeat_s=0.025, status_every=3, odometry_every=2, max_speed_mm_s=200,
                ramp_mm_s_per_ms=4)
ENABLE, STOP = int(CommandFlags.ENABLE), int(CommandFlags.STOP)


def _serial(kind: int, robot: int, payload: bytes, *, version: int = PROTOCOL_VERSION, good_crc: bool = True) -> bytes:
    raw = bytes((version, kind, robot)) + bytes(2) + payload
    return cobs_encode(raw + (crc16(raw) ^ (0 if good_crc else 0x0F0F)).to_bytes(2, "big")) + b"\x00"


class Pair:
    """One robot on both firmwares, stepped together; each step's results compared."""

    def __init__(self, wire: str, **settings):
        options = {**SETTINGS, **settings}
        self.wire = wire
        self.firmwares = [
            MockRobotFirmware(ROBOT, seed=11, unique_id=0xC0FFEE, wire=wire, **options),
            CRobotFirmware(ROBOT, seed=12, unique_id=0xC0FFEE, wire=wire, **options),
        ]
        self.boots: list[list[int]] = [[], []]
        self.base_session = [0, 0]
        self.ms = 0
        self.travel = np.array([0.0, 0.0])
        self.steps = 0
        self.compare("boot", [self._boot(i, fw) for i, fw in enumerate(self.firmwares)])

    # --- normalising ----------------------------------------------------------------------------

    def _boot(self, i: int, fw) -> list:
        out = fw.boot(self.ms / 1000, self.travel)
        self.boots[i].append(fw.snapshot().boot_id)
        self.base_session[i] = fw.snapshot().session
        return out

    def _relative(self, i: int, message, isr_ahead: bool = False):
        changes = {}
        if isr_ahead and type(message).__name__ in ("ReceiveCounters", "Status"):
            # The C firmware counts a stop in its receive interrupt, ahead of the main loop: a
            # counter sent in the middle of a chunk already holds the stops later in that chunk.
            changes["frames" if type(message).__name__ == "ReceiveCounters" else "unknown_stops"] = 0
        if hasattr(message, "boot_id"):
            changes["boot_id"] = self.boots[i].index(message.boot_id) if message.boot_id in self.boots[i] else -1
        if hasattr(message, "session"):
            changes["session"] = (message.session - self.base_session[i]) & 0xFFFF
        return dataclasses.replace(message, **changes) if changes else message

    def _decoded(self, unit):
        if isinstance(unit, CanFrame):
            return decode_can(unit.arbitration_id, unit.data, is_fd=unit.fd)
        return decode_frame(unit[:-1]).message

    def _view(self, i: int, fw, out: list, isr_ahead: bool = False) -> tuple:
        snap = fw.snapshot()
        replies = [repr(self._relative(i, self._decoded(unit), isr_ahead)) for unit in out]
        return (
            snap.state, snap.errors, snap.latch_reason, snap.last_command_seq, snap.speed_mm_s.tolist(),
            snap.commands_received, snap.counters, self.boots[i].index(snap.boot_id),
            (snap.session - self.base_session[i]) & 0xFFFF, replies,
        )

    def compare(self, what: str, outs: list[list], isr_ahead: bool = False) -> None:
        self.steps += 1
        python, c = (self._view(i, fw, out, isr_ahead) for i, (fw, out) in enumerate(zip(self.firmwares, outs)))
        assert python == c, f"step {self.steps} ({what}) at {self.ms} ms:\npython {python}\nc      {c}"

    # --- what a step can be ---------------------------------------------------------------------

    def put(self, make, what: str, after_ms: int = 1) -> None:
        """Give each firmware the unit ``make(i, fw)`` returns."""
        self.ms += after_ms
        outs = [fw.receive(make(i, fw), self.ms / 1000, RANGES, self.travel) for i, fw in enumerate(self.firmwares)]
        self.compare(what, outs)

    def tick(self, after_ms: int = 1) -> None:
        self.ms += after_ms
        self.travel = self.travel + after_ms * 0.1
        self.compare("tick", [fw.tick(self.ms / 1000, self.travel) for fw in self.firmwares])

    def reboot(self, after_ms: int = 1) -> None:
        self.ms += after_ms
        self.compare("reboot", [self._boot(i, fw) for i, fw in enumerate(self.firmwares)])

    def set(self, what: str, **attributes) -> None:
        for fw in self.firmwares:
            for name, value in attributes.items():
                setattr(fw, name, value)
        self.tick()

    def overrun(self, count: int) -> None:
        for fw in self.firmwares:
            fw.note_overrun(count)
        self.tick(0)

    # --- units ----------------------------------------------------------------------------------

    def raw(self, ident: int, payload: bytes, *, kind: int | None = None, robot: int = ROBOT, **serial) -> object:
        """A CAN frame on ``ident``, or the serial frame of the same kind and robot with ``payload``."""
        if self.wire == "serial":
            return _serial(ident >> 5 if kind is None else kind, robot if ident else 0, payload, **serial)
        return CanFrame(ident, payload, self.wire == "can_fd")

    def message(self, message) -> object:
        if self.wire == "serial":
            return encode_frame(message)
        ident, data = encode_can(message)
        return CanFrame(ident, bytes(data), self.wire == "can_fd")

    def command(self, seq: int, left: int, right: int, flags: int = ENABLE, after_ms: int = 1) -> None:
        message = Command(ROBOT, seq & 0xFFFF, (float(left), float(right)), CommandFlags(flags))
        self.put(lambda i, fw: self.message(message), f"command {seq}", after_ms)

    def release(self, first_seq: int, *, session_delta: int = 0, boot_delta: int = 0, after_ms: int = 1) -> None:
        def make(i, fw):
            snap = fw.snapshot()
            return self.message(Release(ROBOT, (snap.boot_id + boot_delta) & 0xFFFF,
                                        (snap.session + session_delta) & 0xFFFF, first_seq & 0xFFFF))
        self.put(make, f"release {first_seq} {session_delta:+d} {boot_delta:+d}", after_ms)

    def secure(self, kind: str, freshness: int, *, key: bytes = KEY, first_seq: int = 1, seq: int = 1,
               speeds=(60.0, 60.0), boot_delta: int = 0) -> None:
        def make(i, fw):
            snap = fw.snapshot()
            boot = (snap.boot_id + boot_delta) & 0xFFFF
            if kind == "release":
                return self.message(secure_release(Release(ROBOT, snap.boot_id, snap.session, first_seq), key, boot,
                                                   freshness))
            return self.message(secure_command(Command(ROBOT, seq, speeds, CommandFlags.ENABLE), key, boot, freshness))
        self.put(make, f"secure {kind} {freshness}")

    def same(self, unit, what: str, after_ms: int = 1) -> None:
        self.put(lambda i, fw: unit, what, after_ms)

    def burst(self, makes, split: int, what: str) -> None:
        """Serial: the units ``make(i, fw)`` of ``makes`` in one stream, cut in two chunks at byte ``split``."""
        self.ms += 1
        outs = []
        for i, fw in enumerate(self.firmwares):
            stream = b"".join(bytes(make(i, fw)) for make in makes)
            cut = min(split, len(stream))
            outs.append([unit for chunk in (stream[:cut], stream[cut:])
                         for unit in fw.receive(chunk, self.ms / 1000, RANGES, self.travel)])
        self.compare(what, outs, isr_ahead=True)

    def release_unit(self, first_seq: int, session_delta: int = 0):
        def make(i, fw):
            snap = fw.snapshot()
            return self.message(Release(ROBOT, snap.boot_id, (snap.session + session_delta) & 0xFFFF, first_seq & 0xFFFF))
        return make


def _bad_crc8(ident: int, payload: bytes) -> bytes:
    good = crc8(checksum_input(ident, payload))
    return payload[:-1] + bytes(((good + 1) & 0xFF,))


def _corrupt_units(pair: Pair) -> list[tuple[str, object]]:
    """Corrupt and foreign units of every kind the rules name, as (what, unit)."""
    command_id, release_id = can_id(MessageKind.COMMAND, ROBOT), can_id(MessageKind.RELEASE, ROBOT)
    good = encode_can(Command(ROBOT, 40000, (10.0, 10.0), CommandFlags.ENABLE))[1]
    units = [
        ("bad crc-8", pair.raw(command_id, _bad_crc8(command_id, bytes(good)))),
        ("release bad crc-8", pair.raw(release_id, _bad_crc8(release_id, bytes(8)))),
        ("short command", pair.raw(command_id, bytes(good)[:5])),
        ("long command", pair.raw(command_id, bytes(good) + b"\x01")),
        ("reserved flag bits", pair.raw(command_id, _bad_crc8(command_id, bytes(6) + b"\x80\x00"))),
        ("other robot", pair.raw(can_id(MessageKind.COMMAND, OTHER), _bad_crc8(can_id(MessageKind.COMMAND, OTHER),
                                                                              bytes(8)), robot=OTHER)),
        ("robot-to-host kind", pair.raw(can_id(MessageKind.HEARTBEAT, ROBOT), bytes(8))),
        ("secure on the wrong length", pair.raw(can_id(MessageKind.SECURE_COMMAND, ROBOT), bytes(8))),
    ]
    if pair.wire == "serial":
        units += [
            ("bad crc-16", _serial(MessageKind.COMMAND, ROBOT, bytes(8), good_crc=False)),
            ("bad crc-16 to another", _serial(MessageKind.COMMAND, OTHER, bytes(8), good_crc=False)),
            ("version 2", _serial(MessageKind.COMMAND, ROBOT, bytes(good), version=2)),
            ("version 2 to another", _serial(MessageKind.COMMAND, OTHER, bytes(good), version=2)),
            ("malformed cobs", b"\x05\x01\x00"),
            ("too short", b"\x02\x01\x01\x00"),
            ("overlong", bytes([9]) * 300 + b"\x00"),
            ("noise", bytes(range(1, 60)) + b"\x00"),
            ("empty frames", b"\x00\x00\x00"),
            ("stop to another", _serial(MessageKind.EMERGENCY_STOP, OTHER, b"\x01")),
            ("half a command", bytes(pair.message(Command(ROBOT, 1, (0.0, 0.0))))[:9]),
        ]
    else:
        units += [("random id", CanFrame(0x3E7, bytes(3), pair.wire == "can_fd"))]
    return units


def _stop(pair: Pair, payload: bytes, robot: int = 0) -> object:
    return pair.raw(0, payload, kind=MessageKind.EMERGENCY_STOP, robot=robot)


def test_a_stop_after_a_release_in_one_serial_chunk_wins_on_both():
    # The C firmware brakes for a stop in its receive interrupt, ahead of the main loop: the frames
    # before the stop in the stream must still be taken before it, not after (a Release would undo it).
    pair = Pair("serial")
    stop = _stop(pair, b"\x01")
    command = pair.message(Command(ROBOT, 1, (90.0, 90.0), CommandFlags.ENABLE))
    for split in (0, 7, 19, 1000):
        pair.burst([pair.release_unit(1), lambda i, fw: command, lambda i, fw: stop], split, f"release, stop at {split}")
        assert all(fw.latched and not fw.speed_mm_s.any() for fw in pair.firmwares)
    pair.burst([lambda i, fw: stop, pair.release_unit(1), lambda i, fw: command], 5, "stop, release")
    assert not any(fw.latched for fw in pair.firmwares)


@pytest.mark.parametrize("wire", ["can", "can_fd", "serial"])
def test_a_scripted_session_counts_and_answers_alike(wire):
    pair = Pair(wire)
    pair.command(1, 100, 100)  # latched from boot: taken, not obeyed
    pair.release(2, session_delta=1)  # stale: a session that is not current
    pair.release(2, boot_delta=1)  # stale: another boot
    pair.release(2)
    pair.release(2)  # released already: ignored, answered
    pair.command(1, 100, 100)  # older than first_seq
    pair.command(2, 150, -150)  # ramped
    for _ in range(5):
        pair.tick()
    pair.command(3, 500, -500, after_ms=10)  # clamped to the limit
    pair.command(3, 0, 0)  # a replay
    pair.command(2, 0, 0)  # older
    pair.command(4 + 32768, 0, 0)  # half the seq space ahead: stale
    for what, unit in _corrupt_units(pair):
        pair.same(unit, what)
    pair.command(4, 0, 0, flags=0)  # no ENABLE: idle, braked at once
    pair.command(5, 80, 80)
    for _ in range(12):
        pair.tick(5)
    pair.command(6, 80, 80, flags=ENABLE | STOP)  # host stop
    pair.release(7)
    pair.command(7, 90, 90)
    pair.same(_stop(pair, b"\x01"), "stop")
    pair.same(_stop(pair, b"\xc8"), "stop with an unknown reason")
    pair.same(_stop(pair, b""), "empty stop")
    pair.same(_stop(pair, bytes(5), robot=ROBOT), "long stop to this robot")
    pair.release(8, session_delta=-1)  # the session before the stop
    pair.release(8)
    pair.command(8, 120, 120)
    for _ in range(30):  # the watchdog trips
        pair.tick(3)
    pair.command(9, 50, 50)  # latched by the watchdog: not obeyed
    pair.set("motor fault", hardware=HealthFlags.MOTOR_FAULT)
    pair.release(10)  # FAULT stays while the fault is there, the watchdog trip is cleared
    pair.set("fault gone", hardware=HealthFlags.LOW_BATTERY)
    pair.release(10)
    pair.command(10, 70, 70)
    pair.set("stop input", stop_input=True)
    pair.release(11)  # refused while the input is active, not counted stale
    pair.command(11, 70, 70)
    pair.tick(30)
    pair.set("stop input off", stop_input=False)
    pair.release(12)
    pair.command(12, 30, 30)
    pair.overrun(3)
    pair.set("bus error", hardware=HealthFlags.BUS_ERROR)
    for _ in range(8):
        pair.tick(25)
    pair.reboot()
    pair.release(1)
    pair.command(1, 60, 60)
    for _ in range(4):
        pair.tick(25)


@pytest.mark.parametrize("wire", ["can_fd", "serial"])
@pytest.mark.parametrize("require_auth", [False, True])
def test_authentication_counts_alike(wire, require_auth):
    pair = Pair(wire, auth_key=KEY, require_auth=require_auth)
    pair.release(1)  # plain: taken unless require_auth
    pair.command(1, 40, 40)
    pair.same(pair.raw(can_id(MessageKind.COMMAND, ROBOT), bytes(8)), "plain and corrupt: a CRC failure first")
    pair.secure("release", 5, key=bytes(16))
    pair.secure("release", 5, first_seq=2)
    pair.secure("command", 5, seq=2)  # freshness not above the last
    pair.secure("command", 6, seq=2, boot_delta=1)  # signed for another boot
    pair.secure("command", 7, seq=2, speeds=(300.0, 300.0))
    pair.secure("command", 8, seq=2)  # fresh MAC, stale seq
    pair.same(_stop(pair, b"\x00"), "stop: never authenticated")
    pair.tick(25)


def test_a_robot_without_a_key_takes_no_secure_frame_alike():
    pair = Pair("serial")
    pair.secure("release", 1, key=bytes(16))  # the C firmware's zeros are no key
    pair.secure("command", 2, key=KEY)


def _random_step(pair: Pair, rng: np.random.Generator, seq: int) -> int:
    roll = rng.random()
    if roll < 0.35:
        seq += int(rng.choice([1, 1, 1, 0, -1, 2, 30000]))
        pair.command(seq, int(rng.integers(-400, 401)), int(rng.integers(-400, 401)),
                     int(rng.choice([ENABLE, ENABLE, 0, ENABLE | STOP])), int(rng.integers(0, 15)))
    elif roll < 0.5:
        pair.release(seq + 1, session_delta=int(rng.choice([0, 0, 1, -1])), after_ms=int(rng.integers(0, 10)))
    elif roll < 0.7:
        pair.tick(int(rng.integers(0, 40)))
    elif roll < 0.8:
        what, unit = _corrupt_units(pair)[int(rng.integers(0, len(_corrupt_units(pair))))]
        pair.same(unit, what)
    elif roll < 0.85:
        pair.same(_stop(pair, bytes(rng.integers(0, 256, int(rng.integers(0, 3)), dtype=np.uint8))), "stop")
    elif roll < 0.9:
        pair.set("health", hardware=HealthFlags(int(rng.choice([0, 0, 2, 4, 8, 16]))))
    elif roll < 0.95:
        pair.set("stop input", stop_input=bool(rng.random() < 0.3))
    elif pair.wire == "serial" and roll < 0.975:  # several frames in one stream, cut anywhere
        corrupt = _corrupt_units(pair)[int(rng.integers(0, len(_corrupt_units(pair))))][1]
        choices = [pair.release_unit(seq + 1), pair.release_unit(seq + 1, 1), lambda i, fw: _stop(pair, b"\x02"),
                   lambda i, fw: pair.message(Command(ROBOT, (seq + 1) & 0xFFFF, (70.0, 70.0), CommandFlags.ENABLE)),
                   lambda i, fw: corrupt]
        makes = [choices[int(k)] for k in rng.integers(0, len(choices), int(rng.integers(2, 5)))]
        pair.burst(makes, int(rng.integers(0, 80)), "burst")
    else:
        pair.same(bytes(rng.integers(0, 256, int(rng.integers(1, 50)), dtype=np.uint8)) if pair.wire == "serial"
                  else CanFrame(int(rng.integers(1, 1 << 11)), bytes(rng.integers(0, 256, int(rng.integers(0, 9)),
                                                                                     dtype=np.uint8))),
                  "random bytes")
    return seq


@pytest.mark.parametrize("wire", ["can", "serial"])
@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_random_sessions_count_and_answer_alike(wire, seed):
    pair = Pair(wire)
    rng = np.random.default_rng(seed)
    seq = 0
    for _ in range(400):
        seq = _random_step(pair, rng, seq)
