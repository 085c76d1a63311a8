"""Outputs are written whole or not at all, claimed by one run at a time, and stamped with a digest."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from colony.errors import ColonyError, OutputBusyError, OutputError
from colony.files import OutputLock, Staged, atomic_output, json_digest, write_text


def leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_a_write_that_fails_keeps_the_previous_file_removes_its_temporary_and_names_the_file(tmp_path):
    target = tmp_path / "results.json"
    target.write_text("previous\n")
    with pytest.raises(OutputError) as info:
        with atomic_output(target) as aside:
            aside.write_text("half of a new fi")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert str(target) in str(info.value) and "No space left on device" in str(info.value)
    assert info.value.errno == errno.ENOSPC and isinstance(info.value, OSError)
    assert target.read_text() == "previous\n"
    assert leftovers(tmp_path) == []


def test_an_interrupt_inside_the_block_leaves_no_temporary_and_no_target(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(tmp_path / "w.npz") as aside:
            assert aside.suffix == ".npz" and aside.parent == tmp_path
            aside.write_bytes(b"partial")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_a_colony_error_inside_the_block_passes_through_unchanged(tmp_path):
    class Refused(ColonyError, OSError):
        pass

    with pytest.raises(Refused):
        with atomic_output(tmp_path / "x.txt"):
            raise Refused("a reason of its own")


def test_an_unwritable_folder_is_named(tmp_path):
    with pytest.raises(OutputError, match="missing.*x.txt"):
        write_text(tmp_path / "missing" / "x.txt", "text")


def test_a_file_beyond_the_size_limit_is_refused_and_the_old_one_kept(tmp_path):
    """A real failed write (the file-size limit of the process, as a full disk would) midway through a file."""
    target = tmp_path / "results.json"
    target.write_text("previous\n")
    script = textwrap.dedent(f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        from colony.files import write_text
        from colony.errors import OutputError
        try:
            write_text({str(target)!r}, "x" * 16342)
        except OutputError as err:
            print(err)
            sys.exit(3)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 3, result.stderr
    assert str(target) in result.stdout and "File too large" in result.stdout
    assert target.read_text() == "previous\n"
    assert leftovers(tmp_path) == []


HOLD = textwrap.dedent("""
    import sys
    from colony.files import OutputLock
    lock = OutputLock.{kind}(sys.argv[1]).acquire()
    print("held", flush=True)
    sys.stdin.read()
    lock.release()
""")


def holder(target, kind="file"):
    """A process that claims ``target`` and holds it until its stdin closes."""
    process = subprocess.Popen([sys.executable, "-c", HOLD.format(kind=kind), str(target)], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline() == "held\n"
    return process


def test_a_second_run_is_refused_naming_the_first_ones_process(tmp_path):
    target = tmp_path / "same.cds"
    first = holder(target)
    try:
        lock = json.loads((tmp_path / "same.cds.lock").read_text())
        assert lock["pid"] == first.pid
        with pytest.raises(OutputBusyError, match=rf"--bus-log '.*same.cds' is being written by another run: "
                                                  rf"process {first.pid} \(") as info:
            OutputLock.file(target, "--bus-log").acquire()
        assert info.value.pid == first.pid and isinstance(info.value, OSError)
    finally:
        first.stdin.close()
        first.wait(timeout=60)
    assert not (tmp_path / "same.cds.lock").exists(), "a released claim removes its lock file"
    with OutputLock.file(target) as lock:
        assert lock.held and lock.took_over is None


def test_a_stale_lock_left_by_a_killed_run_is_taken_over(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    killed = holder(folder, kind="folder")
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=60)
    assert (folder / ".colony.lock").exists()
    with OutputLock.folder(folder) as lock:
        assert lock.took_over == killed.pid
        assert json.loads((folder / ".colony.lock").read_text())["pid"] == os.getpid()
    assert not (folder / ".colony.lock").exists()


def test_two_claims_in_one_process_exclude_each_other(tmp_path):
    with OutputLock.file(tmp_path / "a.npz"):
        with pytest.raises(OutputBusyError, match=f"process {os.getpid()}"):
            OutputLock.file(tmp_path / "a.npz").acquire()
        with OutputLock.file(tmp_path / "b.npz"):  # another output is free
            pass


def test_a_staged_file_holds_its_claim_until_commit_or_discard(tmp_path):
    for end in ("commit", "discard"):
        staged = Staged(tmp_path / f"{end}.cds", tmp_path / f"{end}.part.cds")
        staged.claim("--out")
        staged.partial.write_text("rows")
        with pytest.raises(OutputBusyError):
            Staged(staged.path, tmp_path / "other.part").claim()
        getattr(staged, end)()
        assert not staged.path.with_name(staged.path.name + ".lock").exists()
        assert staged.path.exists() == (end == "commit") and not staged.partial.exists()
        Staged(staged.path, tmp_path / "next.part").claim()  # free again (released at the end of the test)


def test_the_digest_survives_a_json_round_trip_and_changes_with_any_value():
    value = {"seed": 3, "distance": [[0.1, 1e-300, 146.83], [2.0, 0.0, 1 / 3]], "bias": False, "name": "maze"}
    digest = json_digest(value)
    assert json_digest(json.loads(json.dumps(value))) == digest
    assert json_digest({**value, "digest": "anything"}) == digest
    edited = json.loads(json.dumps(value))
    edited["distance"][0][2] = 1468.3
    assert json_digest(edited) != digest
    assert json_digest({**value, "bias": 0}) != digest


def test_a_refused_run_never_names_the_dead_process_of_a_stale_lock_as_the_holder(tmp_path):
    """The holder signs a lock it took over just after locking it; a run refused in between reads the
    dead run's name, which must not be told as the holder."""
    import fcntl
    import json
    import os
    import socket
    import subprocess

    from colony.errors import OutputBusyError
    from colony.files import OutputLock

    dead = subprocess.Popen(["true"])
    dead.wait()
    target = tmp_path / "out.cds"
    lock_path = target.with_name("out.cds.lock")
    lock_path.write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(), "command": "colony record"}))
    holder = os.open(lock_path, os.O_RDWR)
    try:
        fcntl.flock(holder, fcntl.LOCK_EX | fcntl.LOCK_NB)  # the winner, not yet signed
        with pytest.raises(OutputBusyError) as refused:
            OutputLock.file(target).acquire()
        assert refused.value.pid is None and str(dead.pid) not in str(refused.value)
        assert "a process that has not yet signed its lock file" in str(refused.value)
        os.pwrite(holder, json.dumps({"pid": os.getpid(), "host": socket.gethostname()}).ljust(200).encode(), 0)
        with pytest.raises(OutputBusyError) as refused:  # once signed, the live holder is named
            OutputLock.file(target).acquire()
        assert refused.value.pid == os.getpid()
    finally:
        os.close(holder)
