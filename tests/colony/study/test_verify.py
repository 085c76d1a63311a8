"""``--resume --verify K`` and ``--verify-all``: a task file's digest finds damage, not a deliberate edit;
recomputing reused tasks (runs are deterministic) finds a forged file whose digest was recomputed."""

from __future__ import annotations

import json

import pytest

from colony import cli
from colony.files import json_digest

from tiny_study import tiny_toml


def forge(path):
    """Scale a reused task's rule distances in the maze by 0.9 and recompute its digest: still a valid file."""
    result = json.loads(path.read_text())
    cell = result["worlds"]["maze"]["controllers"]["rule"]
    cell["distance"] = [[d * 0.9 for d in row] for row in cell["distance"]]
    result.pop("digest")
    path.write_text(json.dumps({**result, "digest": json_digest(result)}))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A tiny study of one variant and two seeds, run once: its config and its output."""
    folder = tmp_path_factory.mktemp("verify")
    config = folder / "study.toml"
    config.write_text(tiny_toml(seeds="0-1"))
    out = folder / "out"
    assert cli.main(["study", str(config), "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    return config, out


def test_verify_finds_a_forged_task_whose_digest_was_recomputed_and_refuses_the_reused_set(finished, capsys):
    config, out = finished
    forged = out / "tasks" / "base" / "seed_1.json"
    kept = forged.read_bytes()
    try:
        forge(forged)
        forgery = forged.read_bytes()
        capsys.readouterr()
        assert cli.main(["study", str(config), "--out", str(out), "--jobs", "1", "--quiet", "--resume",
                         "--verify", "3"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1
        assert "--verify recomputed 2 of the 2 reused tasks and 1 differ from their files: " in err
        assert str(forged) in err and "--verify-all" in err
        assert forged.read_bytes() == forgery  # refused, not overwritten: the user may look at it
    finally:
        forged.write_bytes(kept)


def test_verify_all_rewrites_a_forged_task_and_names_it(finished, capsys):
    config, out = finished
    forged = out / "tasks" / "base" / "seed_0.json"
    kept = forged.read_bytes()
    results = (out / "variants" / "base" / "results.json").read_bytes()
    forge(forged)
    capsys.readouterr()
    assert cli.main(["study", str(config), "--out", str(out), "--jobs", "1", "--quiet", "--resume",
                     "--verify-all"]) == 0
    captured = capsys.readouterr()
    assert "0 computed, 2 reused" in captured.out and "2 of them recomputed to verify: 1 identical, 1 differed" \
        in captured.out
    assert f"rewrote {forged}: recomputing it gave other results" in captured.err
    assert json.loads(forged.read_text())["worlds"] == json.loads(kept)["worlds"]
    assert (out / "variants" / "base" / "results.json").read_bytes() == results


def test_verify_of_honest_files_passes_and_says_so(finished, capsys):
    config, out = finished
    capsys.readouterr()
    assert cli.main(["study", str(config), "--out", str(out), "--jobs", "1", "--quiet", "--resume", "--verify"]) == 0
    assert "2 of them recomputed to verify: 2 identical)" in capsys.readouterr().out


def test_verify_without_resume_is_refused(finished, capsys):
    config, out = finished
    assert cli.main(["study", str(config), "--out", str(out), "--verify", "1"]) == 2
    assert "--verify and --verify-all check the tasks --resume reuses; give --resume too" in capsys.readouterr().err
