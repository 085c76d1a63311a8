"""The collection tool's closing lines on the robots: who confirmed the stop, what each robot counted."""

from tools.collect_run import robot_line, stop_lines

from firmware_protocol import LatchReason, RobotDiagnostics, StopResult


def test_the_stop_lines_name_the_robots_that_did_not_confirm():
    assert stop_lines(None) == []
    lines = stop_lines(StopResult(confirmed=(1, 2, 3, 5), unconfirmed=(4,)))
    assert lines == ["emergency stop confirmed by robots 1-3, 5",
                     "emergency stop NOT confirmed by robot 4: check that they stand still"]


def test_a_robot_line_shows_who_it_is_and_only_the_counts_that_are_not_zero():
    line = robot_line(RobotDiagnostics(
        3, protocol_version=3, build_id=0x10203, unique_id=0xBEEF, other_unique_ids=(0xF00D,),
        latch_reason=LatchReason.WATCHDOG, crc_failures=2, stale_releases=1,
    ))
    assert line == ("robot 3: unique id 0x0000beef, build 0x010203, protocol 3, latch watchdog, "
                    "ALSO unique id 0x0000f00d on this id; crc failures 2, stale releases 1")
    assert robot_line(RobotDiagnostics(4)).endswith("unique id ?, build ?, protocol ?, latch ?; no faults counted")
