"""The host's verdicts on heartbeats and statuses (robot_trust), judged directly (no session, no bus)."""

import pytest

from firmware_protocol.host.robot_state import RobotRecord
from firmware_protocol.host.robot_trust import HeartbeatVerdict as V
from firmware_protocol.host.robot_trust import SentSeqs, judge_heartbeat, status_trusted
from firmware_protocol.wire.messages import Heartbeat, Status
from firmware_protocol.wire.schema import PROTOCOL_VERSION
from firmware_protocol.wire.vocabulary import LatchReason, RobotState

OLD_BOOT, NEW_BOOT = 0x1111, 0x2222


def record(boot_id=OLD_BOOT, newest=None, reported=None, robot_status=None):
    rec = RobotRecord(3)
    rec.boot_id = boot_id
    rec.newest_heartbeat_seq = newest
    rec.newest_report_seq = reported
    rec.robot_status = robot_status
    return rec


def sent(*seqs, size=256):
    out = SentSeqs(size)
    for seq in seqs:
        out.add(seq)
    return out


def heartbeat(seq, boot_id=OLD_BOOT, state=RobotState.RUNNING, **kw):
    return Heartbeat(3, state, last_command_seq=seq, boot_id=boot_id, **kw)


def test_sent_seqs_keeps_exactly_the_newest_size_rounds():
    window = sent(*range(1, 6), size=3)  # 1 and 2 fell out
    assert [seq in window for seq in range(0, 7)] == [False, False, False, True, True, True, False]
    assert window.newest == 5 and bool(window)
    assert not SentSeqs() and SentSeqs().newest is None


def test_sent_seqs_default_window_is_256_rounds():
    window = sent(*range(1, 300))
    assert 300 - 256 - 1 not in window and 300 - 256 in window


def test_a_seq_sent_twice_in_the_window_stays_known_until_both_rounds_fell_out():
    # The discarded seq is the oldest round's: the newest rounds' seqs must stay.
    window = sent(7, 8, 9, size=3)
    window.add(10)  # 7 falls out, not 8
    assert 7 not in window and all(seq in window for seq in (8, 9, 10))


def test_the_first_heartbeat_of_an_untrusted_robot_is_a_reboot():
    assert judge_heartbeat(record(boot_id=None), heartbeat(0, state=RobotState.BOOT), sent(5)) is V.REBOOT


def test_before_the_host_sent_anything_a_new_boot_is_trusted_and_the_old_one_current():
    assert judge_heartbeat(record(), heartbeat(0, boot_id=NEW_BOOT, state=RobotState.BOOT), SentSeqs()) is V.REBOOT
    assert judge_heartbeat(record(), heartbeat(0, state=RobotState.STOPPED), SentSeqs()) is V.CURRENT


def test_a_new_boot_is_believed_only_with_a_seq_newer_than_the_old_boot_s_newest():
    rec = record(newest=100, reported=100)
    window = sent(*range(90, 110))
    assert judge_heartbeat(rec, heartbeat(101, boot_id=NEW_BOOT), window) is V.REBOOT  # one newer: evidence
    assert judge_heartbeat(rec, heartbeat(100, boot_id=NEW_BOOT), window) is V.REPLAYED  # the same seq: a recording
    assert judge_heartbeat(rec, heartbeat(99, boot_id=NEW_BOOT), window) is V.REPLAYED
    assert judge_heartbeat(rec, heartbeat(120, boot_id=NEW_BOOT), window) is V.REPLAYED  # not sent


def test_a_new_boot_s_seq_must_not_be_older_than_the_newest_report():
    rec = record(newest=100, reported=105)
    window = sent(*range(90, 110))
    assert judge_heartbeat(rec, heartbeat(105, boot_id=NEW_BOOT), window) is V.REBOOT
    assert judge_heartbeat(rec, heartbeat(104, boot_id=NEW_BOOT), window) is V.REPLAYED


def test_a_new_boot_without_evidence_is_suspected_only_for_a_hello_or_seq_zero():
    rec = record(newest=100)
    window = sent(*range(90, 110))
    assert judge_heartbeat(rec, heartbeat(0, boot_id=NEW_BOOT, state=RobotState.STOPPED), window) is V.SUSPECTED
    assert judge_heartbeat(rec, heartbeat(50, boot_id=NEW_BOOT, state=RobotState.BOOT), window) is V.SUSPECTED
    # A BOOT hello carries no evidence even with a seq sent lately.
    assert judge_heartbeat(rec, heartbeat(105, boot_id=NEW_BOOT, state=RobotState.BOOT), window) is V.SUSPECTED
    assert judge_heartbeat(rec, heartbeat(50, boot_id=NEW_BOOT, state=RobotState.STOPPED), window) is V.REPLAYED


def test_a_heartbeat_of_the_current_boot_older_than_the_newest_seen_or_not_sent_is_replayed():
    rec = record(newest=100)
    window = sent(*range(90, 110))
    assert judge_heartbeat(rec, heartbeat(100), window) is V.CURRENT
    assert judge_heartbeat(rec, heartbeat(101), window) is V.CURRENT
    assert judge_heartbeat(rec, heartbeat(99), window) is V.REPLAYED
    assert judge_heartbeat(rec, heartbeat(200), window) is V.REPLAYED
    assert judge_heartbeat(record(newest=None), heartbeat(200), window) is V.CURRENT  # took no command yet


@pytest.mark.parametrize("junk", [{"protocol_version": PROTOCOL_VERSION - 1}, {"schema_hash": 0x0BAD}])
def test_an_incompatible_heartbeat_is_junk_unless_it_is_a_new_boot_with_evidence(junk):
    rec = record(newest=100, reported=100)
    window = sent(*range(90, 110))
    assert judge_heartbeat(rec, heartbeat(101, **junk), window) is V.JUNK
    assert judge_heartbeat(rec, heartbeat(0, boot_id=NEW_BOOT, **junk), window) is V.JUNK
    assert judge_heartbeat(rec, heartbeat(101, boot_id=NEW_BOOT, **junk), window) is V.REBOOT


def test_a_status_is_trusted_only_of_the_trusted_boot_and_a_session_not_older():
    known = Status(3, OLD_BOOT, 500, LatchReason.HOST_STOP)
    rec = record(robot_status=known)
    assert status_trusted(rec, Status(3, OLD_BOOT, 500))
    assert status_trusted(rec, Status(3, OLD_BOOT, 501))
    assert not status_trusted(rec, Status(3, OLD_BOOT, 499))  # an older session: a recording
    assert not status_trusted(rec, Status(3, NEW_BOOT, 501))
    assert not status_trusted(record(boot_id=None), Status(3, OLD_BOOT, 501))
    assert status_trusted(record(robot_status=None), Status(3, OLD_BOOT, 1))
    # The newest believed Status of a previous boot sets no bound on the new boot's sessions.
    rebooted = record(boot_id=NEW_BOOT, robot_status=known)
    assert status_trusted(rebooted, Status(3, NEW_BOOT, 1))
