"""The C firmware as C: warning-free builds, clean under ASan and UBSan, its reply time, and a Cortex-M build.

The Cortex-M check needs Debian's gcc-arm-none-eabi and libnewlib-arm-none-eabi (CI installs
them); without them it is skipped, saying so.
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_protocol.mock.c_library import C_DIR, SANITIZERS, WARNINGS

HERE = Path(__file__).resolve().parent
COMPILER = shutil.which("cc") or shutil.which("gcc")
ARM = shutil.which("arm-none-eabi-gcc")
FIRMWARE = [C_DIR / "colony_firmware.c", C_DIR / "colony_auth.c", C_DIR / "colony_protocol.c"]
REPLY_BUDGET_NS = 1_000_000
"""docs/bridge.md's reply-time budget: a command's replies handed to the HAL within 1 ms of its frame."""
HOST_MARGIN = 200
"""The host must meet the budget 200 times over: docs/bridge.md's estimate of how many more instructions a
second this host retires than a 48 MHz Cortex-M0+."""
FLASH_LIMIT, RAM_LIMIT, STACK_LIMIT = 10 * 1024, 1024, 640
"""The example robot image's flash, static RAM and worst call chain's stack stay within what docs/bridge.md promises."""
LIBGCC_DIVISION = re.compile(r"__aeabi_(u?idiv|u?idivmod|u?ldivmod)|__(u?div|u?mod)[sd]i3")
SOFT_FLOAT = re.compile(r"__aeabi_[fd]|__(add|sub|mul|div|neg|cmp|eq|ne|lt|le|gt|ge|unord)[sdt]f[23]|__(fix|float)")

pytestmark = pytest.mark.skipif(COMPILER is None, reason="no C compiler (cc or gcc) on PATH")


def _compile(out: Path, *flags: str, sources=()) -> Path:
    result = subprocess.run(
        [COMPILER, *WARNINGS, *flags, f"-I{C_DIR}", *map(str, sources), "-o", str(out)],
        capture_output=True, text=True, check=False, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def harnesses(tmp_path_factory):
    """The harness built plain (-O2, for timing) and with AddressSanitizer and UndefinedBehaviorSanitizer."""
    folder = tmp_path_factory.mktemp("c_harness")
    sources = [HERE / "firmware_harness.c", *FIRMWARE]
    return {
        "plain": _compile(folder / "harness", "-O2", sources=sources),
        "sanitized": _compile(folder / "harness_sanitized", "-O1", *SANITIZERS, sources=sources),
    }


def test_the_firmware_compiles_without_a_warning_for_the_host(tmp_path):
    for source in [*FIRMWARE, C_DIR / "colony_mock_hal.c"]:
        _compile(tmp_path / (source.stem + ".o"), "-O2", "-c", sources=[source])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_firmware_is_clean_under_asan_and_ubsan_on_random_traffic(harnesses, seed):
    result = subprocess.run([str(harnesses["sanitized"]), "20000", str(seed)], capture_output=True, text=True,
                            timeout=300, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "runtime error" not in result.stderr and "Sanitizer" not in result.stderr, result.stderr
    assert "steps 80000 failures 0" in result.stdout


@pytest.mark.parametrize(("bug", "report"), [
    ("overflow", "AddressSanitizer: heap-buffer-overflow"), ("signed", "runtime error: signed integer overflow"),
])
def test_the_sanitized_build_does_catch_a_planted_bug(harnesses, bug, report):
    # The control for the test above: a sanitizer missing from the build would pass it too.
    result = subprocess.run([str(harnesses["sanitized"]), "0", "0", bug], capture_output=True, text=True,
                            timeout=60, check=False)
    assert result.returncode != 0 and report in result.stderr, result.stderr


def test_a_command_is_answered_well_within_the_reply_time_budget(harnesses):
    result = subprocess.run([str(harnesses["plain"]), "1000", "1"], capture_output=True, text=True, timeout=120,
                            check=False)
    assert result.returncode == 0, result.stdout
    times = {wire: float(ns) for wire, ns in re.findall(r"ns_per_command (\w+) (\d+)", result.stdout)}
    assert set(times) == {"can", "serial"}
    for wire, ns in times.items():  # the fastest batch of 1000: the machine's load does not move it up
        assert 0 < ns * HOST_MARGIN < REPLY_BUDGET_NS, f"{wire}: {ns:.0f} ns a command on this host"


def test_the_mock_runs_clean_under_asan_and_ubsan(tmp_path):
    # The sanitized shared library inside Python: ASan's runtime must be loaded first (LD_PRELOAD).
    from firmware_protocol.mock.c_library import build_library

    library = build_library(tmp_path / "sanitized", sanitize=True)
    runtime = subprocess.run([COMPILER, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(runtime):
        pytest.skip(f"{COMPILER} has no libasan.so to preload")
    env = {
        **os.environ, "LD_PRELOAD": runtime, "ASAN_OPTIONS": "detect_leaks=0",
        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1", "COLONY_C_FIRMWARE_LIBRARY": str(library),
        "PYTHONPATH": os.pathsep.join([str(HERE.parents[2]), str(HERE.parent)]),
    }
    result = subprocess.run([sys.executable, str(HERE / "sanitized_mock.py")], capture_output=True, text=True,
                            timeout=300, env=env, check=False)
    assert result.returncode == 0, result.stdout + result.stderr[-3000:]
    assert "Sanitizer" not in result.stderr and "runtime error" not in result.stderr, result.stderr[-3000:]
    assert result.stdout.split() == ["can", "ok", "can_fd", "ok", "serial", "ok"], result.stdout


ARM_FLAGS = ("-std=c99", "-mthumb", "-Os", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffunction-sections",
             "-fdata-sections")
OWN_CODE = [C_DIR / "colony_firmware.c", C_DIR / "colony_auth.c", C_DIR / "colony_hal_example.c"]
"""The firmware's own code (the generated codec also holds physical-unit helpers in double the firmware never calls)."""


def _arm_build(tmp_path: Path, cpu: str) -> tuple[Path, list[Path]]:
    """The example robot image for ``cpu``, and its objects (each compiled with -fstack-usage)."""
    objects = []
    for source in [C_DIR / "colony_hal_example.c", *FIRMWARE]:
        obj = tmp_path / f"{source.stem}-{cpu}.o"
        result = subprocess.run([ARM, *ARM_FLAGS, f"-mcpu={cpu}", "-fstack-usage", f"-I{C_DIR}", "-c", str(source),
                                 "-o", str(obj)], capture_output=True, text=True, check=False, timeout=120)
        assert result.returncode == 0, result.stderr
        objects.append(obj)
    elf = tmp_path / f"robot-{cpu}.elf"
    result = subprocess.run(
        [ARM, f"-mcpu={cpu}", "-mthumb", "-Wl,--gc-sections", "--specs=nano.specs", "--specs=nosys.specs",
         *map(str, objects), "-o", str(elf)], capture_output=True, text=True, check=False, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    return elf, objects


def _undefined(tool: str, obj: Path) -> set[str]:
    out = subprocess.run([tool, "-u", str(obj)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


def _frames(objects: list[Path]) -> dict[str, int]:
    """Each function's own stack frame, bytes, from the .su files -fstack-usage wrote (all static)."""
    frames = {}
    for obj in objects:
        for line in obj.with_suffix(".su").read_text().splitlines():
            where, size, kind = line.rsplit("\t", 2)
            assert kind == "static", line  # no alloca, no variable-length array
            frames[where.rsplit(":", 1)[-1]] = int(size)
    return frames


def _calls(tool: str, objects: list[Path]) -> dict[str, set[str]]:
    """Who calls whom, from the objects' call relocations (the firmware calls the HAL through
    pointers: those calls are charged apart)."""
    calls: dict[str, set[str]] = {}
    for obj in objects:
        out = subprocess.run([tool, "-dr", str(obj)], capture_output=True, text=True, check=True).stdout
        current = None
        for line in out.splitlines():
            head = re.match(r"^[0-9a-f]+ <([^>]+)>:", line)
            if head:
                current = head.group(1)
                calls.setdefault(current, set())
            elif current and (call := re.search(r"R_ARM_THM_(?:CALL|JUMP24)\s+(\S+)", line)):
                calls[current].add(call.group(1))
            elif current and re.search(r"\sblx\s", line):
                calls[current].add(HAL)
    return calls


HAL = "<a HAL function>"


def worst_stack(frames: dict[str, int], calls: dict[str, set[str]], root: str, hal_frame: int) -> int:
    """The deepest chain of frames from ``root``; every indirect call (the HAL) is charged ``hal_frame``."""
    frames = {**frames, HAL: hal_frame}
    seen: dict[str, int] = {}

    def depth(name: str, path: tuple[str, ...]) -> int:
        if name in seen:
            return seen[name]
        assert name not in path, f"recursion through {name}"
        below = max((depth(callee, (*path, name)) for callee in calls.get(name, ()) if callee in frames), default=0)
        seen[name] = frames.get(name, 0) + below
        return seen[name]

    return depth(root, ())


@pytest.mark.skipif(ARM is None, reason="no arm-none-eabi-gcc: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi")
@pytest.mark.parametrize("cpu", ["cortex-m0plus", "cortex-m4"])
def test_the_firmware_builds_for_a_cortex_m_without_warnings_division_or_floating_point(tmp_path, cpu):
    elf, objects = _arm_build(tmp_path, cpu)
    sizes = subprocess.run([ARM.replace("gcc", "size"), str(elf)], capture_output=True, text=True, check=True).stdout
    text, data, bss = (int(n) for n in sizes.splitlines()[1].split()[:3])
    assert text + data <= FLASH_LIMIT and data + bss <= RAM_LIMIT, sizes
    nm = ARM.replace("gcc", "nm")
    symbols = subprocess.run([nm, str(elf)], capture_output=True, text=True, check=True).stdout
    names = {line.split()[-1] for line in symbols.splitlines() if line.strip()}
    assert {"colony_fw_on_can", "colony_fw_poll", "colony_auth_tag", "main"} <= names
    # Nothing in the image, and nothing the firmware's own objects ask for, is a libgcc division or
    # a soft-float routine (the M0+ has no divider and neither core has a double FPU).
    for obj in objects:
        wanted = _undefined(nm, obj)
        assert not {n for n in wanted if LIBGCC_DIVISION.match(n)}, (obj.name, wanted)
        if obj.stem.rsplit("-", 1)[0] in {source.stem for source in OWN_CODE}:
            assert not {n for n in wanted if SOFT_FLOAT.match(n)}, (obj.name, wanted)
    assert not {n for n in names if LIBGCC_DIVISION.match(n) or SOFT_FLOAT.match(n)}, sorted(names)
    # The worst stack from the interrupt entry and from the main loop's entry points, each HAL call
    # charged 64 bytes; docs/bridge.md states the figure for the M0+.
    frames, calls = _frames(objects), _calls(ARM.replace("gcc", "objdump"), objects)
    roots = ("colony_fw_on_can", "colony_fw_on_serial", "colony_fw_poll", "colony_fw_boot", "board_can_received",
             "colony_fw_serial_isr", "main")
    worst = {root: worst_stack(frames, calls, root, 64) for root in roots}
    print(cpu, "worst stack", worst, "flash", text + data, "ram", data + bss)
    assert 0 < worst["main"] <= STACK_LIMIT and all(0 < n <= STACK_LIMIT for n in worst.values()), worst
