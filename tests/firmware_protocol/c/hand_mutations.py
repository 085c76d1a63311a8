"""Hand-written mutation testing of the C firmware (mutmut does not reach C).

Each mutation is one plausible programming error in ``firmware_protocol/c/colony_firmware.c`` or
``colony_auth.c``: a (file, old text, new text, what the bug is) replacement whose old text occurs
exactly once. For each, the source tree is copied to a temporary folder, the change applied, the
shared library rebuilt (``build_library``, pointed at by ``COLONY_C_FIRMWARE_LIBRARY``) and the C
firmware's tests run (``tests/firmware_protocol/c/`` and ``tests/firmware_protocol/mock/test_c_firmware.py``,
``-x -q``, except the test that drives the mock colony under ASan). A mutant is *killed* when the
tests fail, *survived* when they pass, *stillborn* when it does not compile (the library is built with
``-Werror``: a mutant that leaves a variable or function unused is refused by the compiler, which is
a kill too, but tells nothing about the tests; the list below avoids such mutants).

Run from anywhere (not collected by pytest: no ``test_`` prefix, and the work is under ``__main__``)::

    python tests/firmware_protocol/c/hand_mutations.py             # every mutation, then the tally
    python tests/firmware_protocol/c/hand_mutations.py 3 17 40     # only these (numbers as listed)
    python tests/firmware_protocol/c/hand_mutations.py --list      # list them, check each applies

Each mutant takes about 10 s on one core (the C tests only). Exit status 1 if any survived.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[3]
COPIED = ("firmware_protocol", "tests", "colony", "pyproject.toml")
TESTS = ("tests/firmware_protocol/c/", "tests/firmware_protocol/mock/test_c_firmware.py")
DESELECT = "not test_the_mock_runs_clean_under_asan_and_ubsan"
"""Drives MockColony and Link, rewritten elsewhere: not part of the firmware's own tests here."""
TIMEOUT_S = 600

FW = "firmware_protocol/c/colony_firmware.c"
AUTH = "firmware_protocol/c/colony_auth.c"


class Mutation(NamedTuple):
    file: str
    old: str
    new: str
    bug: str


MUTATIONS = [
    # --- wheels, brake, ramp, limit -----------------------------------------------------------
    Mutation(FW, "if ((left != 0 || right != 0) && isr_stop_pending(fw)) {", "if (0) {",
             "set_wheels does not brake again for a stop an interrupt latched during the HAL call"),
    Mutation(FW, "    fw->last_ramp_ms = now_ms(fw);\n    set_wheels(fw, 0, 0);", "    set_wheels(fw, 0, 0);",
             "a brake does not restart the ramp's clock (the next ramp step counts from before the brake)"),
    Mutation(FW, "        elapsed = (int32_t)fw->config.watchdog_ms;\n", "",
             "the ramp's elapsed time is not capped at watchdog_ms"),
    Mutation(FW, "    fw->last_ramp_ms = now;\n    step =", "    step =",
             "the ramp's clock is not restarted at each update"),
    Mutation(FW, "        if (change > step) {", "        if (change >= step) {",
             "a target exactly one step away counts as not reached (ramp_clamps)"),
    Mutation(FW, "            applied -= step;", "            applied += step;",
             "ramping down moves the wheel the wrong way"),
    Mutation(FW, "if (next[0] != fw->speed_mm_s[0] || next[1] != fw->speed_mm_s[1]) {",
             "if (next[0] != fw->speed_mm_s[0] && next[1] != fw->speed_mm_s[1]) {",
             "the ramp applies a change only when both wheels change"),
    Mutation(FW, "            (void)ramp(fw, now);\n", "",
             "poll does not move the ramp on (only commands do)"),
    Mutation(FW, "if (ramping(fw) && until > 1) {", "if (0) {",
             "next event is not 1 ms ahead while ramping"),
    Mutation(FW, "    if (speed > limit) {", "    if (speed >= limit) {",
             "a speed exactly at the limit counts as cut (speed_clamps)"),
    Mutation(FW, "return (int16_t)-limit;", "return (int16_t)limit;",
             "a speed below -max is clamped to +max"),
    Mutation(FW, "    if (speed < -limit) {\n        *cut = 1;\n", "    if (speed < -limit) {\n",
             "a reverse speed cut is not counted (speed_clamps)"),
    Mutation(FW, "        if (!ramp(fw, now)) {", "        if (ramp(fw, now)) {",
             "ramp_clamps counts the commands reached at once instead of the others"),
    Mutation(FW, "        fw->state = COLONY_ROBOT_STATE_IDLE;\n        brake(fw);",
             "        fw->state = COLONY_ROBOT_STATE_IDLE;\n        fw->target_mm_s[0] = 0;\n"
             "        fw->target_mm_s[1] = 0;\n        (void)ramp(fw, now);",
             "a command without ENABLE ramps to zero instead of braking at once"),
    # --- latch, session, stop -----------------------------------------------------------------
    Mutation(FW, "        fw->session = (uint16_t)(fw->session + 1u);\n", "",
             "the session is not bumped when a released robot latches"),
    Mutation(FW, "    if (!colony_fw_latched(fw)) {\n        fw->session", "    if (1) {\n        fw->session",
             "the session is bumped at every latch, also while already latched"),
    Mutation(FW, "    if (fw->state != COLONY_ROBOT_STATE_FAULT) {\n        fw->state = COLONY_ROBOT_STATE_STOPPED;",
             "    {\n        fw->state = COLONY_ROBOT_STATE_STOPPED;",
             "a stop turns FAULT into STOPPED"),
    Mutation(FW, "    brake(fw);\n    return changed;", "    return changed;",
             "a latch does not brake"),
    Mutation(FW, "int changed = !colony_fw_latched(fw) || fw->latch_reason != reason;",
             "int changed = !colony_fw_latched(fw);",
             "a stop input pressed while latched for another reason is not told to the host"),
    Mutation(FW, "            latch_and_tell(fw, COLONY_LATCH_HOST_STOP);", "            brake(fw);",
             "a STOP command brakes but does not latch"),
    Mutation(FW, "            latch_and_tell(fw, COLONY_LATCH_HOST_STOP);",
             "            (void)latch(fw, COLONY_LATCH_HOST_STOP);",
             "a STOP command latches without telling the host (no Heartbeat, Status)"),
    Mutation(FW, "        fw->isr_stops_taken = fw->isr.stops;\n", "",
             "an interrupt's stop is never marked done: latched and told again at every call"),
    Mutation(FW, "    fw->hal.set_wheels(fw->hal.context, 0, 0);\n    fw->isr.stops", "    fw->isr.stops",
             "the interrupt's stop does not brake (waits for the main loop)"),
    Mutation(FW, "if (length != COLONY_EMERGENCY_STOP_LENGTH || reason > COLONY_STOP_REASON_LINK_LOST) {\n"
                 "        ++fw->counters.unknown_stops;",
             "if (length != COLONY_EMERGENCY_STOP_LENGTH && reason > COLONY_STOP_REASON_LINK_LOST) {\n"
             "        ++fw->counters.unknown_stops;",
             "main loop: a stop of the wrong length with a known first byte is not counted unknown"),
    Mutation(FW, "        ++fw->counters.frames;\n        on_emergency_stop(fw, length", "        on_emergency_stop(fw, length",
             "main loop: a CAN stop frame is not counted in frames"),
    Mutation(FW, "reason > COLONY_STOP_REASON_LINK_LOST) {\n        fw->isr.unknown_stops",
             "reason >= COLONY_STOP_REASON_LINK_LOST) {\n        fw->isr.unknown_stops",
             "interrupt: a stop for LINK_LOST counts as unknown"),
    Mutation(FW, "if (raw[2] != COLONY_BROADCAST_ID && raw[2] != robot_id) {",
             "if (raw[2] != COLONY_BROADCAST_ID && raw[3] != robot_id) {",
             "a serial stop's robot id read from the wrong header byte (one addressed to this robot is ignored)"),
    Mutation(FW, "if (colony_crc16(raw, body, 0xFFFFu) != (uint16_t)((raw[body] << 8) | raw[body + 1u])) {", "if (0) {",
             "a serial stop latches without its CRC-16 checking"),
    Mutation(FW, "if (stop > 0 && !fw->isr.serial_used) {", "if (stop > 0) {",
             "a serial stop the interrupt took is taken again by the main loop (counted twice)"),
    Mutation(FW, "    check_stop_input(fw);\n",
             "    if (fw->state == COLONY_ROBOT_STATE_RUNNING) {\n        check_stop_input(fw);\n    }\n",
             "poll reads the stop input only while RUNNING"),
    # --- health -------------------------------------------------------------------------------
    Mutation(FW, "        fw->state = COLONY_ROBOT_STATE_FAULT;\n        send_heartbeat(fw, fw->state);\n",
             "        fw->state = COLONY_ROBOT_STATE_FAULT;\n",
             "a motor fault is not told to the host at once"),
    Mutation(FW, "uint8_t before = colony_fw_errors(fw);", "uint8_t before = 0u;",
             "a health flag already told is told again at every check (heartbeat flood)"),
    Mutation(FW, "    if (health & COLONY_HEALTH_FLAGS_BUS_ERROR) {", "    if (0) {",
             "BUS_ERROR from the hardware is never reported"),
    Mutation(FW, "    fw->bus_error = 0u; /* reported */\n", "",
             "BUS_ERROR stays set after the heartbeat that reported it"),
    # --- commands: freshness, answers ---------------------------------------------------------
    Mutation(FW, "(ahead == 0u || ahead >= 0x8000u)", "(ahead == 0u || ahead > 0x8000u)",
             "a seq exactly 32768 ahead counts as fresh"),
    Mutation(FW, "(ahead == 0u || ahead >= 0x8000u)", "(ahead >= 0x8000u)",
             "a repeated seq counts as fresh"),
    Mutation(FW, "if (fw->has_seq && (ahead", "if ((ahead",
             "the first command after boot is compared with seq 0 (0 and 32768.. refused)"),
    Mutation(FW, "if (--fw->odometry_countdown == 0u) {", "if (fw->odometry_countdown-- == 0u) {",
             "odometry every (odometry_every + 1)-th command"),
    Mutation(FW, "    fw->last_obeyed_ms = now;\n", "",
             "an obeyed command does not restart the watchdog"),
    Mutation(FW, "ms_since(now, fw->last_obeyed_ms) > (int32_t)fw->config.watchdog_ms",
             "ms_since(now, fw->last_obeyed_ms) >= (int32_t)fw->config.watchdog_ms",
             "the watchdog trips at exactly watchdog_ms (not after it)"),
    # --- release ------------------------------------------------------------------------------
    Mutation(FW, "    if (!colony_fw_latched(fw)) {\n        /* a Release", "    if (0) {\n        /* a Release",
             "a Release acts while released"),
    Mutation(FW, "} else if (fw->hal.read_stop_input != NULL && fw->hal.read_stop_input(fw->hal.context)) {",
             "} else if (0) {",
             "a Release is accepted while the stop input is active"),
    Mutation(FW, "} else if (release->boot_id != fw->boot_id || release->session != fw->session) {",
             "} else if (release->boot_id != fw->boot_id && release->session != fw->session) {",
             "a Release is accepted with only the boot id (or only the session) matching"),
    Mutation(FW, "        ++fw->counters.stale_releases;", "",
             "stale_releases is not incremented"),
    Mutation(FW, "        fw->watchdog_tripped = 0u;\n", "",
             "an accepted Release does not clear WATCHDOG_TRIPPED"),
    Mutation(FW, "|| !(fw->hardware & COLONY_HEALTH_FLAGS_MOTOR_FAULT)) {", "|| (fw->hardware & COLONY_HEALTH_FLAGS_MOTOR_FAULT)) {",
             "a FAULT is released while the motor fault persists (and kept once it is gone)"),
    Mutation(FW, "fw->newest_seq = (uint16_t)(release->first_seq - 1u);", "fw->newest_seq = (uint16_t)release->first_seq;",
             "after a Release the command of first_seq is stale"),
    Mutation(FW, "            fw->has_seq = 1u;\n        }\n    }\n    send_status(fw);", "        }\n    }\n    send_status(fw);",
             "a Release after boot leaves 'no seq yet': commands older than first_seq are fresh"),
    # --- heartbeat, status, identity, counters ------------------------------------------------
    Mutation(FW, "if (ms_since(now, fw->next_heartbeat_ms) >= 0) {", "if (ms_since(now, fw->next_heartbeat_ms) > 0) {",
             "the heartbeat goes 1 ms late"),
    Mutation(FW, "uint32_t due = fw->next_heartbeat_ms + fw->config.heartbeat_ms;",
             "uint32_t due = now + fw->config.heartbeat_ms;",
             "the heartbeat schedule drifts by each poll's lateness"),
    Mutation(FW, "if (--fw->status_countdown == 0u) {", "if (fw->status_countdown-- == 0u) {",
             "counters every (status_every + 1)-th heartbeat"),
    Mutation(FW, "if (periodic || colony_fw_latched(fw)) {", "if (periodic) {",
             "Status and Identity not sent with every heartbeat while latched"),
    Mutation(FW, "msg.unknown_stops = (uint8_t)((fw->counters.unknown_stops + fw->isr.unknown_stops) & 0xFFu);",
             "msg.unknown_stops = (uint8_t)(fw->counters.unknown_stops & 0xFFu);",
             "Status leaves out the stops the interrupt counted unknown"),
    Mutation(FW, "msg.bus_off_count = (uint8_t)((fw->counters.bus_off_count + fw->isr.bus_offs) & 0xFFu);",
             "msg.bus_off_count = (uint8_t)(fw->counters.bus_off_count & 0xFFu);",
             "Status leaves out the bus-offs the HAL reported"),
    Mutation(FW, "received.frames = (uint16_t)(counted->frames + fw->isr.stop_frames);",
             "received.frames = (uint16_t)counted->frames;",
             "ReceiveCounters.frames leaves out the stop frames the interrupt took"),
    Mutation(FW, "received.overruns = (uint16_t)(counted->overruns + fw->isr.overruns);",
             "received.overruns = (uint16_t)counted->overruns;",
             "ReceiveCounters.overruns leaves out what the HAL reported"),
    Mutation(FW, "safety.stale_releases = (uint8_t)counted->stale_releases;",
             "safety.stale_releases = (uint8_t)counted->stale_commands;",
             "SafetyCounters.stale_releases carries stale_commands (copy-paste)"),
    Mutation(FW, "if (fw->state == COLONY_ROBOT_STATE_RUNNING) {\n        status |= COLONY_SENSOR_STATUS_MOTORS_ENABLED;",
             "if (!colony_fw_latched(fw)) {\n        status |= COLONY_SENSOR_STATUS_MOTORS_ENABLED;",
             "MOTORS_ENABLED reported while IDLE too"),
    Mutation(FW, "if (r[i] > COLONY_RANGE_NO_ECHO ||", "if (r[i] >= COLONY_RANGE_NO_ECHO ||",
             "a NO_ECHO range is reported as BLOCKED"),
    Mutation(FW, "msg.right_travel_mm = odometry_code(travel[1], fw->travel_at_boot[1]);",
             "msg.right_travel_mm = odometry_code(travel[1], fw->travel_at_boot[0]);",
             "the right wheel's odometry counts from the left wheel's travel at boot"),
    # --- boot, init, hardware watchdog --------------------------------------------------------
    Mutation(FW, "    memset(&fw->counters, 0, sizeof fw->counters);\n", "",
             "a reboot keeps the counters"),
    Mutation(FW, "    fw->has_seq = 0u;\n", "",
             "a reboot keeps 'a seq was taken' (commands below the old newest are stale)"),
    Mutation(FW, "    fw->last_freshness = 0u;\n", "",
             "a reboot keeps the authentication freshness"),
    Mutation(FW, "    if (fw->booted && boot_id == fw->boot_id) {\n", "    if (0) {\n",
             "a reboot may keep the boot id when random16 keeps repeating"),
    Mutation(FW, "(config->require_auth && config->wire == COLONY_WIRE_CAN)) {", "0) {",
             "init accepts require_auth on classic CAN"),
    Mutation(FW, "ms_since(now_ms(fw), start) <= (int32_t)fw->config.poll_budget_ms",
             "ms_since(now_ms(fw), start) < (int32_t)fw->config.poll_budget_ms",
             "a poll taking exactly the budget does not kick"),
    Mutation(FW, "if (fw->hal.kick_watchdog != NULL && ms_since(now_ms(fw), start) <= (int32_t)fw->config.poll_budget_ms) {",
             "if (fw->hal.kick_watchdog != NULL && ms_since(now_ms(fw), start) <= (int32_t)fw->config.watchdog_ms) {",
             "the hardware watchdog is kicked even when the poll overran its budget (watchdog_ms taken for the budget)"),
    Mutation(FW, "ms_since(now_ms(fw), start) <= (int32_t)", "ms_since(now, start) <= (int32_t)",
             "the poll's time is measured before its heartbeats are sent (a hung send still kicks)"),
    # --- authentication -----------------------------------------------------------------------
    Mutation(FW, "freshness <= fw->last_freshness", "freshness < fw->last_freshness",
             "a secure frame with the last freshness again is taken (replay)"),
    Mutation(FW, "colony_auth_tag(fw->config.auth_key, signed_bytes, sizeof signed_bytes) != mac",
             "((colony_auth_tag(fw->config.auth_key, signed_bytes, sizeof signed_bytes) ^ mac) & 0xFFFFFFu) != 0u",
             "the MAC is compared on 3 bytes"),
    Mutation(FW, "    fw->last_freshness = freshness;\n", "",
             "the freshness of a frame taken is not remembered"),
    Mutation(AUTH, "    while (length > BLOCK_BYTES) {", "    while (length >= BLOCK_BYTES) {",
             "BLAKE2s: a message of a whole number of blocks is compressed with no final block"),
    # --- serial receive -----------------------------------------------------------------------
    Mutation(FW, "                ++fw->counters.overruns;\n", "",
             "an overlong serial frame is not counted an overrun"),
    Mutation(FW, "} else if (fw->rx_length < sizeof fw->rx) {", "} else if (fw->rx_length <= sizeof fw->rx) {",
             "the serial receive buffer takes one byte past its end"),
    Mutation(FW, "} else if (at < COLONY_MAX_FRAME) {", "} else if (at <= COLONY_MAX_FRAME) {",
             "the interrupt's serial buffer takes one byte past its end"),
]


def apply(tree: Path, mutation: Mutation) -> None:
    path = tree / mutation.file
    text = path.read_text()
    count = text.count(mutation.old)
    if count != 1:
        raise ValueError(f"{mutation.bug!r}: its old text occurs {count} times in {mutation.file}")
    path.write_text(text.replace(mutation.old, mutation.new))


def copy_tree(into: Path) -> Path:
    tree = into / "tree"
    tree.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", ".hypothesis", ".pytest_cache", "*.so", "*.o")
    for name in COPIED:
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, tree / name, ignore=ignore)
        else:
            shutil.copy2(source, tree / name)
    return tree


def run(tree: Path) -> tuple[str, str]:
    """("killed" | "survived" | "stillborn" | "timeout", the tail of the output) for the tree as it is."""
    env = {**os.environ, "PYTHONPATH": str(tree), "COLONY_C_FIRMWARE_CACHE": str(tree.parent / "cache")}
    build = subprocess.run(
        [sys.executable, "-c", "from firmware_protocol.mock.c_library import build_library, _cache_dir; "
                               "print(build_library(_cache_dir()))"],
        cwd=tree, env=env, capture_output=True, text=True, check=False, timeout=TIMEOUT_S,
    )
    if build.returncode != 0:
        return "stillborn", build.stderr.strip().splitlines()[-1] if build.stderr.strip() else ""
    env["COLONY_C_FIRMWARE_LIBRARY"] = build.stdout.strip()
    try:
        result = subprocess.run(
            [sys.executable, "-m", "pytest", *TESTS, "-x", "-q", "-p", "no:cacheprovider", "--hypothesis-seed=0",
             "-k", DESELECT], cwd=tree, env=env, capture_output=True, text=True, check=False, timeout=TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        return "timeout", ""
    lines = [line for line in result.stdout.splitlines() if line.strip()]
    failed = [line for line in lines if line.startswith("FAILED") or line.startswith("ERROR")]
    return ("survived" if result.returncode == 0 else "killed"), (failed or lines[-1:] or [""])[0]


def main(argv: list[str]) -> int:
    if "--list" in argv:
        with tempfile.TemporaryDirectory() as folder:
            tree = copy_tree(Path(folder))
            for number, mutation in enumerate(MUTATIONS, 1):
                apply(tree, mutation)  # raises if its old text is not found exactly once
                shutil.copy2(ROOT / mutation.file, tree / mutation.file)
                print(f"{number:3d} {Path(mutation.file).name}: {mutation.bug}")
        return 0
    chosen = [int(a) for a in argv] or list(range(1, len(MUTATIONS) + 1))
    tally: dict[str, list[int]] = {}
    with tempfile.TemporaryDirectory() as folder:
        base = Path(folder)
        started = time.monotonic()
        (base / "unmutated").mkdir()
        outcome, detail = run(copy_tree(base / "unmutated"))
        if outcome != "survived":
            print(f"the unmutated tests do not pass ({outcome}): {detail}")
            return 2
        print(f"unmutated: pass ({time.monotonic() - started:.0f} s)", flush=True)
        for number in chosen:
            mutation = MUTATIONS[number - 1]
            work = base / f"m{number}"
            work.mkdir()
            tree = copy_tree(work)
            apply(tree, mutation)
            started = time.monotonic()
            outcome, detail = run(tree)
            tally.setdefault(outcome, []).append(number)
            print(f"{number:3d} {outcome:9s} {time.monotonic() - started:4.0f} s  {mutation.bug}"
                  + (f"\n      {detail}" if outcome != "survived" else ""), flush=True)
            shutil.rmtree(work, ignore_errors=True)
    print("\n" + ", ".join(f"{name} {len(numbers)}" for name, numbers in sorted(tally.items())))
    for name in ("survived", "stillborn", "timeout"):
        if tally.get(name):
            print(f"{name}: {' '.join(map(str, tally[name]))}")
    return 1 if tally.get("survived") else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
