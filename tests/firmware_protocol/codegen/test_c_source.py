"""The generated C sources, compiled with the system C compiler, against the golden vectors."""

import shutil
import subprocess
from pathlib import Path

import pytest

import firmware_protocol
from firmware_protocol import DecodeError, DropReason, MessageKind, SerialDecoder, decode_can, decode_frame, layout
from firmware_protocol.codegen.c_source import HEADER_NAME, SOURCE_NAME, c_type, snake
from firmware_protocol.codegen.vectors import load_vectors
from firmware_protocol.wire.cobs import cobs_decode, cobs_encode
from firmware_protocol.wire.crc import crc16
from firmware_protocol.wire.schema import MAX_ROBOT_ID, Role

C_DIR = Path(firmware_protocol.__file__).parent / "c"
COMPILER = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion", "-Wshadow", "-O2"]
STATUS = {"ok": "COLONY_OK", "saturated": "COLONY_SATURATED", "not_finite": "COLONY_ERR_NOT_FINITE"}

pytestmark = pytest.mark.skipif(COMPILER is None, reason="no C compiler (cc, gcc or clang) on PATH")


def _int(value: int) -> str:
    return f"({value + 1} - 1)" if value < -(2**31) + 1 else f"({value})"


def _bytes(hex_text: str) -> str:
    return ", ".join(f"0x{b:02X}" for b in bytes.fromhex(hex_text)) or "0"


def _double(text: str) -> str:
    return {"nan": "NAN", "inf": "INFINITY", "-inf": "(-INFINITY)"}.get(text, text)


BAD_ROBOT_IDS = (MAX_ROBOT_ID + 1, 0xFF)


def _with_robot_id(wire_hex: str, robot_id: int) -> bytes:
    """The golden serial frame (delimiter removed) re-addressed to ``robot_id``, its CRC made valid again."""
    raw = bytearray(cobs_decode(bytes.fromhex(wire_hex)[:-1]))
    raw[2] = robot_id
    body = bytes(raw[:-2])
    return cobs_encode(body + crc16(body).to_bytes(2, "big"))


def _python_readings(case: dict) -> dict[str, float]:
    """What the Python decoder reads for each physical field: mm or mm/s, sentinels as their readings."""
    message = decode_can(case["can"]["id"], bytes.fromhex(case["can"]["data"]), is_fd=case["can"]["fd"])
    first = 4 if message.kind is MessageKind.SENSOR_HIGH else 0
    readings = {}
    for f in layout(message.kind).values:
        if f.name.startswith("range_"):
            readings[f.name] = float(message.range_mm[int(f.name.split("_")[1]) - first])
        elif f.name.startswith(("left_", "right_")):
            vector = message.travel_mm if message.kind is MessageKind.ODOMETRY else message.speed_mm_s
            readings[f.name] = float(vector[0 if f.name.startswith("left_") else 1])
    return readings


def _case(case: dict) -> list[str]:
    kind = MessageKind[case["kind"]]
    item = layout(kind)
    name, label = snake(item.name), case["name"]
    lines = [
        "    {",
        f"        static const uint8_t payload[] = {{{_bytes(case['can']['data'])}}};",
        f"        static const uint8_t wire[] = {{{_bytes(case['serial']['bytes'])}}};",
        f"        colony_{name}_t msg, back;",
        "        colony_frame_t frame;",
        "        uint8_t data[64], out[64];",
        "        int n;",
        "        memset(&msg, 0, sizeof msg);",
    ]
    for f in item.values:
        lines.append(f"        msg.{f.name} = ({c_type(f)}){_int(case['codes'][f.name])};")
    robot = f"{case['robot_id']}u, " if item.checksum is not None else ""
    lines += [
        f'        CHECK(colony_{name}_pack(data, sizeof data, {robot}&msg) == (int)sizeof payload, "{label} pack length");',
        f'        CHECK(memcmp(data, payload, sizeof payload) == 0, "{label} pack bytes");',
        f'        CHECK(colony_{name}_unpack(&back, {robot}payload, sizeof payload) == COLONY_OK, "{label} unpack");',
        *(f'        CHECK(back.{f.name} == msg.{f.name}, "{label} unpack {f.name}");' for f in item.values),
        f'        CHECK(colony_{name}_unpack(&back, {robot}payload, sizeof payload - 1u) == COLONY_ERR_LENGTH, "{label} short");',
    ]
    if item.checksum is not None:
        other = case["robot_id"] % MAX_ROBOT_ID + 1
        lines += [
            "        memcpy(data, payload, sizeof payload);",
            "        data[0] = (uint8_t)(data[0] ^ 0x01u);",
            f'        CHECK(colony_{name}_unpack(&back, {robot}data, sizeof payload) == COLONY_ERR_CHECKSUM, "{label} crc8 bit");',
            f'        CHECK(colony_{name}_unpack(&back, {other}u, payload, sizeof payload) == COLONY_ERR_CHECKSUM, '
            f'"{label} crc8 covers the robot id");',
        ]
    lines += [
        f"        n = colony_frame_encode(out, sizeof out, {int(kind)}u, {case['robot_id']}u, "
        f"{case['serial']['frame_seq']}u, payload, sizeof payload);",
        f'        CHECK(n == (int)sizeof wire && memcmp(out, wire, sizeof wire) == 0, "{label} frame encode");',
        f'        CHECK(colony_frame_decode(&frame, wire, sizeof wire - 1u) == COLONY_OK, "{label} frame decode");',
        f"        CHECK(frame.kind == {int(kind)}u && frame.robot_id == {case['robot_id']}u && "
        f"frame.frame_seq == {case['serial']['frame_seq']}u && frame.length == sizeof payload && "
        f'memcmp(frame.payload, payload, sizeof payload) == 0, "{label} frame fields");',
        "        memcpy(out, wire, sizeof wire);",
        "        out[1] = (uint8_t)(out[1] ^ 0x10u);",
        f'        CHECK(colony_frame_decode(&frame, out, sizeof wire - 1u) != COLONY_OK, "{label} corrupted frame");',
    ]
    readings = _python_readings(case)
    for f in item.values:
        code = case["codes"][f.name]
        if f.role is not Role.PHYSICAL:
            continue
        reading = float.hex(readings[f.name])
        lines.append(
            f"        CHECK(colony_{name}_{f.name}_to_physical(({c_type(f)}){_int(code)}) == {reading}, "
            f'"{label} {f.name} to physical as Python reads it");'
        )
        if code in [int(s) for s in f.sentinels]:
            continue
        lines += [
            "        {",
            f"            {c_type(f)} code;",
            f"            CHECK(colony_{name}_{f.name}_from_physical({reading}, &code) == COLONY_OK && "
            f'code == ({c_type(f)}){_int(code)}, "{label} {f.name} from physical");',
            "        }",
        ]
    if "no_echo" in case["message"]:
        for mask in ("no_echo", "blocked"):
            lines.append(
                f"        CHECK(colony_{name}_{mask}(&back) == {case['message'][mask]}u, "
                f'"{label} {mask} mask as Python reads it");'
            )
    if case["robot_id"] != 0:
        for robot_id in BAD_ROBOT_IDS:
            lines += [
                "        {",
                f"            static const uint8_t readdressed[] = {{{_bytes(_with_robot_id(case['serial']['bytes'], robot_id).hex())}}};",
                f"            CHECK(colony_frame_decode(&frame, readdressed, sizeof readdressed) == COLONY_ERR_INVALID, "
                f'"{label} frame from robot {robot_id} refused");',
                f"            CHECK(colony_frame_encode(out, sizeof out, {int(kind)}u, {robot_id}u, 0u, payload, sizeof payload) "
                f'== COLONY_ERR_INVALID, "{label} frame to robot {robot_id} refused");',
                "        }",
            ]
    return lines + ["    }"]


def _program(vectors: dict) -> str:
    lines = [
        f'#include "{HEADER_NAME}"',
        "#include <math.h>",
        "#include <stdio.h>",
        "#include <string.h>",
        "",
        "static int failures = 0;",
        "static int checks = 0;",
        "#define CHECK(condition, what) do { ++checks; if (!(condition)) { ++failures; "
        'printf("FAIL %s\\n", what); } } while (0)',
        "",
        "int main(void)",
        "{",
        f'    CHECK(COLONY_SCHEMA_HASH == {vectors["schema_hash"]}u, "schema hash");',
        f'    CHECK(COLONY_PROTOCOL_VERSION == {vectors["protocol_version"]}u, "protocol version");',
        '    CHECK(colony_crc16((const uint8_t *)"123456789", 9u, 0xFFFFu) == 0x29B1u, "crc check value");',
        # colony_payload_crc8 covers the identifier's two bytes and length - 1 payload bytes: "12" + "3456789?".
        '    CHECK(colony_payload_crc8(0x3231u, (const uint8_t *)"3456789?", 8u) == 0xDFu, "crc8 check value");',
    ]
    for case in vectors["cases"]:
        lines += _case(case)
    for index, case in enumerate(vectors["rounding"]):
        lines += [
            "    {",
            "        int32_t code = 0;",
            f"        int status = colony_to_code({_double(case['value'])}, {case['scale']}, {case['offset']}, "
            f"{_int(case['min_code'])}, {_int(case['max_code'])}, &code);",
            f'        CHECK(status == {STATUS[case["status"]]}, "rounding {index} status ({case["field"]} {case["value"]})");',
            f'        CHECK(status == COLONY_ERR_NOT_FINITE || code == {_int(case["code"])}, '
            f'"rounding {index} code ({case["field"]} {case["value"]})");',
            "    }",
        ]
    lines += ['    printf("checks %d failures %d\\n", checks, failures);', "    return failures != 0;", "}", ""]
    return "\n".join(lines)


@pytest.fixture(scope="module")
def vector_program(tmp_path_factory) -> Path:
    build = tmp_path_factory.mktemp("c_vectors")
    source = build / "test_vectors.c"
    source.write_text(_program(load_vectors()), encoding="ascii")
    binary = build / "test_vectors"
    result = subprocess.run(
        [COMPILER, *FLAGS, f"-I{C_DIR}", str(source), str(C_DIR / SOURCE_NAME), "-o", str(binary)],
        capture_output=True, text=True, check=False,
    )
    assert result.returncode == 0, result.stderr
    return binary


def test_c_sources_compile_cleanly_on_their_own(tmp_path):
    result = subprocess.run(
        [COMPILER, *FLAGS, "-c", str(C_DIR / SOURCE_NAME), "-o", str(tmp_path / "colony_protocol.o")],
        capture_output=True, text=True, check=False,
    )
    assert result.returncode == 0, result.stderr


def test_c_code_reproduces_every_golden_vector_and_rounding_case(vector_program):
    result = subprocess.run([str(vector_program)], capture_output=True, text=True, check=False, timeout=30)
    assert result.returncode == 0, result.stdout
    vectors = load_vectors()
    checks = int(result.stdout.split()[-3])
    assert checks >= 10 * len(vectors["cases"]) + 2 * len(vectors["rounding"])
    assert result.stdout.strip().endswith("failures 0")


@pytest.mark.parametrize("case", [c for c in load_vectors()["cases"] if c["robot_id"] != 0], ids=lambda c: c["name"])
def test_python_refuses_the_robot_ids_the_c_frame_decoder_refuses(case):
    # The C program above expects COLONY_ERR_INVALID for these frames, Python's plain DecodeError.
    for robot_id in BAD_ROBOT_IDS:
        frame = _with_robot_id(case["serial"]["bytes"], robot_id)
        with pytest.raises(DecodeError, match=f"robot id {robot_id}"):
            decode_frame(frame)
        decoder = SerialDecoder(range(1, MAX_ROBOT_ID + 1))
        assert decoder.feed(frame + b"\x00") == [] and decoder.dropped == {DropReason.FOREIGN_ROBOT: 1}


def test_sentinel_vectors_are_in_the_golden_set():
    # The to_physical and mask checks of the C program bite only if some golden ranges are flagged.
    cases = load_vectors()["cases"]
    assert any(c["message"].get("no_echo") for c in cases) and any(c["message"].get("blocked") for c in cases)
