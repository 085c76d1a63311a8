"""``colony reproduce``: replicates over seeds, each claim's statistics, outputs a researcher can load."""

import csv
import dataclasses
import json

import numpy as np
import pytest

from colony import cli
from colony.control.mlp import MLPController
from colony.study.finding import Finding
from colony.study.kinds import Verdict
from colony.study.report import summary_lines

TINY = ["--robots", "3", "--repetitions", "2", "--world-size", "16", "--train-steps", "20", "--steps-maze", "60",
        "--steps-aggregate", "60", "--steps-empty", "20", "--trials", "3000", "--resamples", "199"]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert cli.main(["reproduce", "--out", str(out), "--quiet", "--seeds", "0-2", "--jobs", "1", *TINY]) == 0
    return out, json.loads((out / "results.json").read_text())


def _typed(summary, findings=None):
    """``summary`` (results.json as read) with its findings typed, or replaced by ``findings``."""
    return {**summary, "findings": [Finding.from_json(f) for f in summary["findings"]] if findings is None
            else findings}


def test_results_have_the_documented_shape(results):
    out, summary = results
    assert set(summary) >= {"distance", "behaviour", "per_seed", "per_seed_behaviour", "findings", "adjustment",
                            "settings", "departures", "choices"}
    assert list(summary["distance"]) == ["maze", "aggregate", "empty"]
    assert list(summary["per_seed"]) == ["0", "1", "2"]
    for world, row in summary["distance"].items():
        assert list(row) == ["rule", "random", "neural"]
        for name, cell in row.items():
            assert set(cell) == {"mean", "std", "steps", "stuck"}
            seeds = [summary["per_seed"][s][world][name]["mean"] for s in summary["per_seed"]]
            assert cell["mean"] == pytest.approx(np.mean(seeds))  # equal robots per seed: pooled = mean of seeds
            assert cell["stuck"] == sum(summary["per_seed"][s][world][name]["stuck"] for s in summary["per_seed"])
    assert summary["settings"]["seeds"] == [0, 1, 2] and summary["settings"]["trials"] == 3000
    for f in summary["findings"]:
        assert f["verdict"] in ("holds", "not significant", "reversed", "refuted", "significantly below")
        assert f["seeds"] == 3 and len(f["per_seed"]) == 3
        if f["kind"] == "never_stuck":
            assert f["p_value"] is None and set(f["counterexamples"]) == {"robots", "seeds"}
        else:
            assert 0 <= f["p_raw"] <= f["p_value"] <= 1 and f["adjustment"].startswith("holm over")
        lo, hi = f["effect"]["ci"]  # null: an end the test cannot bound at 3 seeds
        assert lo is None or hi is None or lo <= hi
        assert f["family"] in ("the paper's claims", "comparisons: neural") and (f["level"] is None) == (f["p_raw"] is None)
    paper = summary["adjustment"]["the paper's claims"]
    assert paper["method"] == "holm" and "aggregate_rule_vs_neural" in paper["claims"]
    assert paper["not_run"] == 0 and "maze_neural_cells_as_rule" in summary["adjustment"]["comparisons: neural"]["claims"]
    for world, row in summary["behaviour"].items():
        for name, cell in row.items():
            assert set(cell) == {"cells", "displacement", "stuck_fraction", "turning", "ever_stuck",
                                 "first_stuck_median"}
            assert cell["cells"] >= 1 and cell["displacement"] <= summary["distance"][world][name]["mean"] + 1e-9
    for name in ("figure4_distance.png", "findings.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    net = MLPController.load(out / "neural_controller.npz")
    assert net.n_inputs == 7 and not net.bias


def test_robots_csv_is_a_tidy_table_matching_results(results):
    out, summary = results
    with (out / "robots.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == ["seed", "world", "controller", "repetition", "robot", "distance", "stuck", "cells",
                             "displacement", "first_stuck", "stuck_fraction", "turning"]
    assert len(rows) == 3 * 3 * 3 * 2 * 3  # seeds x worlds x controllers x repetitions x robots
    maze_rule = [float(r["distance"]) for r in rows if r["world"] == "maze" and r["controller"] == "rule"]
    assert np.mean(maze_rule) == pytest.approx(summary["distance"]["maze"]["rule"]["mean"], rel=1e-12)
    stuck = sum(int(r["stuck"]) for r in rows if r["world"] == "aggregate" and r["controller"] == "random")
    assert stuck == summary["distance"]["aggregate"]["random"]["stuck"]
    cells = [int(r["cells"]) for r in rows if r["world"] == "maze" and r["controller"] == "neural"]
    assert np.mean(cells) == pytest.approx(summary["behaviour"]["maze"]["neural"]["cells"], rel=1e-12)


def test_same_seeds_same_results_json(results, tmp_path):
    out, _ = results
    assert cli.main(["reproduce", "--out", str(tmp_path), "--quiet", "--seeds", "0-2", "--jobs", "2", *TINY]) == 0
    assert (tmp_path / "results.json").read_bytes() == (out / "results.json").read_bytes()
    assert cli.main(["reproduce", "--out", str(tmp_path / "b"), "--quiet", "--seed", "4", *TINY]) == 0
    other = json.loads((tmp_path / "b" / "results.json").read_text())
    assert other["settings"]["seeds"] == [4]


def test_the_summary_claims_all_reproduced_only_when_every_claim_holds(results, capsys):
    _, summary = results
    lines = summary_lines(_typed(summary))
    assert lines[0].startswith("Findings over 3 seeds") and "Holm-adjusted" in lines[0]
    assert len([line for line in lines if "effect" in line and "p=" in line]) == len(summary["findings"])
    found = _typed(summary)["findings"]
    every = _typed(summary, [dataclasses.replace(f, verdict=Verdict.HOLDS) for f in found])
    assert ("The paper's substantive claims (its network against the rule controller): 4 of 4 hold"
            in summary_lines(every))
    assert "The paper's control claims (the random controller, Empty World): 11 of 11 hold." in summary_lines(every)
    one_short = _typed(summary, [dataclasses.replace(f, verdict=Verdict.HOLDS) for f in found[1:]]
                       + [dataclasses.replace(found[0], verdict=Verdict.NOT_SIGNIFICANT)])
    assert ("The paper's control claims (the random controller, Empty World): 10 of 11 hold (1 not significant)."
            in summary_lines(one_short))
    assert any("robots = 3 (paper: 10" in line for line in lines)  # departures are named
    assert any("random controller: each wheel's speed drawn afresh every step" in line for line in lines)
    assert not any("Every setting the paper states" in line for line in lines)


def test_the_summary_counts_counterexamples_and_marks_underpowered_results(results):
    _, summary = results
    stuck = next(f for f in summary["findings"] if f["key"] == "maze_neural_never_stuck")
    refuted = Finding.from_json({**stuck, "verdict": "refuted", "counterexamples": {"robots": 4, "seeds": 2}})
    others = [Finding.from_json(f) for f in summary["findings"] if f["key"] != stuck["key"]]
    lines = summary_lines(_typed(summary, [refuted, *others]))
    assert any("4 robots stuck on 2 of 3 seeds" in line for line in lines)
    assert any(line == "Refuted by counterexample: Maze: neural robots never get stuck (Sec. VI): 4 robots on 2 of "
               "3 seeds." for line in lines)
    weak = [f for f in summary["findings"] if f["verdict"] in ("not significant", "significantly below")]
    assert weak and all("power" in f for f in weak)  # a claim not significant gets its power estimate
    assert any("underpowered: power" in line for line in lines)
    assert all("power" not in f for f in summary["findings"] if f not in weak)


def test_a_finding_reads_back_from_results_json_as_it_was_written(results):
    _, summary = results
    for f in summary["findings"]:
        assert Finding.from_json(f).to_json() == f


def test_no_adjust_and_power_flags(tmp_path):
    out = tmp_path / "plain"
    assert cli.main(["reproduce", "--out", str(out), "--quiet", "--seeds", "0-1", "--jobs", "1", "--no-adjust",
                     "--power", *TINY]) == 0
    summary = json.loads((out / "results.json").read_text())
    assert summary["adjustment"] == {"method": "none"} and summary["settings"]["adjust"] is False
    tested = [f for f in summary["findings"] if f["p_value"] is not None]
    assert all(f["p_value"] == f["p_raw"] and f["adjustment"] == "none" for f in tested)
    assert all("power" in f for f in tested)  # --power: every claim with a test


def test_comparisons_of_other_learners_never_count_as_the_papers_claims(results):
    _, summary = results
    found = _typed(summary)["findings"]
    paper = [dataclasses.replace(f, verdict=Verdict.HOLDS) for f in found if "(comparison)" not in f.claim]
    failing = dataclasses.replace(found[0], key="maze_gradient_as_rule", verdict=Verdict.NOT_SIGNIFICANT,
                                  claim="Maze: gradient performs as well as rule (comparison)")
    lines = summary_lines(_typed(summary, paper + [failing]))
    assert "The paper's control claims (the random controller, Empty World): 11 of 11 hold." in lines
    assert any("1 lines compare further learned controllers" in line for line in lines)


def test_a_second_run_aimed_at_the_same_out_is_refused_naming_the_first(tmp_path, capsys):
    import subprocess
    import sys
    import time

    out = tmp_path / "D"
    first = subprocess.Popen([sys.executable, "-m", "colony.cli", "reproduce", "--out", str(out), "--quiet",
                              "--seeds", "0-5", "--jobs", "1", "--resume", *TINY],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lock = out / ".colony.lock"
    deadline = time.monotonic() + 120
    while not (lock.exists() and lock.read_text().endswith("\n")) and first.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.02)
    try:
        assert json.loads(lock.read_text())["pid"] == first.pid
        assert cli.main(["reproduce", "--out", str(out), "--quiet", "--seeds", "0-1", "--resume", "--trials", "2000",
                         *TINY[:-4]]) == 2
        err = capsys.readouterr().err
        assert f"--out '{out}' is being written by another run: process {first.pid} (" in err
        assert "reproduce --out" in err
    finally:
        stdout, stderr = first.communicate(timeout=600)
    assert first.returncode == 0, stderr
    assert json.loads((out / "results.json").read_text())["settings"]["seeds"] == list(range(6))
    assert not lock.exists()


def test_a_run_killed_holding_the_out_folder_does_not_lock_it_forever(results, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "D"
    killed = subprocess.Popen([sys.executable, "-m", "colony.cli", "reproduce", "--out", str(out), "--quiet",
                               "--seeds", "0-5", "--jobs", "1", *TINY], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not (out / ".colony.lock").exists() and killed.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=60)
    assert (out / ".colony.lock").exists()
    assert cli.main(["reproduce", "--out", str(out), "--quiet", "--seeds", "0-2", "--jobs", "1", "--resume",
                     *TINY]) == 0
    assert (out / "results.json").read_bytes() == (results[0] / "results.json").read_bytes()
    assert not (out / ".colony.lock").exists()


def test_a_failed_write_of_results_json_keeps_the_previous_one_and_names_the_file(results, tmp_path):
    """The file-size limit of the process makes every write beyond 4 kB fail, as a full disk would."""
    import shutil
    import subprocess
    import sys
    import textwrap

    out = tmp_path / "D"
    shutil.copytree(results[0], out)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert len(before["results.json"]) > 4096
    script = textwrap.dedent(f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        from colony import cli
        sys.exit(cli.main({["reproduce", "--out", str(out), "--quiet", "--seeds", "0-2", "--resume", *TINY]!r}))
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert result.returncode == 2, result.stderr
    assert f"colony reproduce: error: cannot write '{out / 'results.json'}': File too large" in result.stderr
    assert "Traceback" not in result.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before  # nothing half-written, no temporaries
