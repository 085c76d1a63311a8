"""The collection tool's outputs: never an existing file without --force, never an input, renamed only when whole."""

import uuid

import numpy as np
import pytest
from tool_runs import partial_files

from colony import load_dataset
from colony.control.mlp import MLPController
from tools.collect_from_robots import main

QUICK = ["--steps", "5", "--quiet", "--mock-watchdog-s", "2"]


@pytest.mark.parametrize("option", ["--out", "--bus-log"])
def test_an_existing_output_is_refused_without_force(option, tmp_path, capsys):
    out, log = tmp_path / "keep.cds", tmp_path / "keep.asc"
    kept = out if option == "--out" else log
    kept.write_bytes(b"an earlier run")
    assert main(["--mock", "can", "--out", str(out), "--bus-log", str(log), *QUICK]) == 2
    err = capsys.readouterr().err
    assert f"{option} {str(kept)!r} exists" in err and "--force" in err
    assert kept.read_bytes() == b"an earlier run" and [p.name for p in tmp_path.iterdir()] == [kept.name]


def test_force_replaces_the_outputs_only_once_the_run_is_done(tmp_path, capsys):
    out, log = tmp_path / "keep.cds", tmp_path / "keep.blf"
    out.write_bytes(b"an earlier recording")
    log.write_bytes(b"an earlier bus log")
    # No robot answers on this bus: the run fails, and the earlier files are as they were.
    silent = ["--interface", "virtual", "--channel", f"colony-silent-{uuid.uuid4().hex}"]
    assert main([*silent, "--out", str(out), "--bus-log", str(log), "--force", *QUICK]) == 2
    err = capsys.readouterr().err
    assert "no heartbeat" in err and "closed file" not in err
    assert out.read_bytes() == b"an earlier recording" and log.read_bytes() == b"an earlier bus log"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.blf", "keep.cds"]
    # With robots, the finished run replaces both.
    assert main(["--mock", "can", "--out", str(out), "--bus-log", str(log), "--force", *QUICK]) == 0
    assert len(load_dataset(out)) == 40 and log.read_bytes() != b"an earlier bus log"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.blf", "keep.cds"]


def test_an_input_is_never_taken_as_an_output(tmp_path, capsys):
    weights = tmp_path / "net.npz"
    genes = np.random.default_rng(0).normal(size=MLPController.chromosome_length(7, 10, 2))
    MLPController.from_chromosome(genes).save(weights)
    before = weights.read_bytes()
    # --resample hold: the network's 0.1 s period is not the default --rate's; the outputs are what is tested
    assert main(["--mock", "can", "--controller", str(weights), "--resample", "hold", "--out", str(weights), "--force",
                 *QUICK]) == 2
    assert f"--out {str(weights)!r} is also an input" in capsys.readouterr().err
    assert weights.read_bytes() == before
    same = tmp_path / "same.asc"
    assert main(["--mock", "can", "--out", str(same), "--bus-log", str(same), "--force", *QUICK]) == 2
    assert "--bus-log" in capsys.readouterr().err and not same.exists()


def test_a_run_that_fails_midway_keeps_its_rows_under_the_temporary_name(tmp_path, monkeypatch, capsys):
    from firmware_protocol.errors import TransportError
    from firmware_protocol.host.link import Link

    cycle, calls = Link.cycle, []

    def failing(link, speeds):
        calls.append(None)
        if len(calls) == 30:
            raise TransportError("the adapter was unplugged")
        return cycle(link, speeds)

    monkeypatch.setattr(Link, "cycle", failing)
    out = tmp_path / "x.cds"
    out.write_bytes(b"an earlier recording")
    assert main(["--mock", "can", "--out", str(out), "--force", "--flush-s", "0.1", *QUICK[2:], "--steps", "100"]) == 2
    err = capsys.readouterr().err
    (partial,) = partial_files(out)
    assert "unplugged" in err and str(partial) in err
    assert out.read_bytes() == b"an earlier recording"
    kept = load_dataset(partial)
    assert kept.metadata["complete"] is False and len(kept) == 8 * 29


def test_a_second_run_on_the_same_out_is_refused_naming_the_first(tmp_path, capsys):
    import signal

    from tool_runs import start_tool, wait_for_rows

    first, out = start_tool(tmp_path, "--mock", "can", name="same.cds")
    try:
        wait_for_rows(first, out, 8)
        assert main(["--mock", "can", "--out", str(out), "--force", *QUICK]) == 2
        err = capsys.readouterr().err
        assert f"--out {str(out)!r} is being written by another run: process {first.pid} (" in err, err
    finally:
        first.send_signal(signal.SIGINT)
        stdout, stderr = first.communicate(timeout=120)
    assert first.returncode == 130, stderr
    rows = int(stdout.split(" rows written to ")[0].rsplit(" ", 1)[1])
    assert len(load_dataset(out)) == rows >= 8  # every row of the run that wrote it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["same.cds"]  # no lock file, no partial file left
