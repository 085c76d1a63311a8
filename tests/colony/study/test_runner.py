"""Backends agree bit for bit; a killed study resumes and recomputes only what was missing."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from colony import cli
from colony.study.config import StudyConfig

from tiny_study import TINY, tiny_toml


def study_file(tmp_path, seeds="0-1", variants=True):
    path = tmp_path / "tiny.toml"
    extra = "[variants.paper]\n[variants.bias.training]\nbias = true\n" if variants else ""
    path.write_text(f'seeds = "{seeds}"\n' + tiny_toml() + extra)
    return path


def outputs(out, variants=("paper", "bias")):
    """The files whose bytes must not depend on the backend."""
    names = ["study.json", "study.md", "robots.csv", *(f"variants/{v}/results.json" for v in variants)]
    return {name: (out / name).read_bytes() for name in names}


def test_local_pool_and_ray_give_identical_results(tmp_path, capsys):
    pytest.importorskip("ray")
    config = study_file(tmp_path)
    got = {}
    for name, flags in {"pool": ["--jobs", "2"], "ray": ["--ray", "--jobs", "2"]}.items():
        out = tmp_path / name
        assert cli.main(["study", str(config), "--out", str(out), "--quiet", *flags]) == 0
        got[name] = outputs(out)
        assert "4 computed, 0 reused" in capsys.readouterr().out
    assert got["ray"] == got["pool"]
    findings = json.loads(got["pool"]["study.json"])["variants"]["paper"]["findings"]
    assert {f["seeds"] for f in findings} == {2}


def test_a_killed_study_resumes_with_only_the_missing_tasks(tmp_path):
    config = study_file(tmp_path, seeds="0-7", variants=False)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "colony.cli", "study", str(config), "--out", str(out), "--jobs", "1", "--quiet"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    tasks = out / "tasks"
    deadline = time.monotonic() + 120
    while not list(tasks.glob("*/seed_*.json")) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    before = {p: p.stat().st_mtime_ns for p in tasks.glob("*/seed_*.json")}
    assert 1 <= len(before) < 8, "the study should have been killed part-way"
    assert not (out / "study.json").exists()
    result = subprocess.run([*command, "--resume"], capture_output=True, text=True, check=True)
    assert f"{8 - len(before)} computed, {len(before)} reused" in result.stdout
    for path, mtime in before.items():
        assert path.stat().st_mtime_ns == mtime
    assert len(list(tasks.glob("*/seed_*.json"))) == 8
    # The resumed study equals one run from scratch.
    fresh = tmp_path / "fresh"
    assert cli.main(["study", str(config), "--out", str(fresh), "--jobs", "1", "--quiet"]) == 0
    assert outputs(out, ("base",)) == outputs(fresh, ("base",))


def test_resume_keeps_only_tasks_of_the_same_settings_and_an_earlier_run_needs_a_flag(tmp_path, capsys):
    config = study_file(tmp_path, seeds="0")
    out = tmp_path / "out"
    run = ["study", str(config), "--out", str(out), "--quiet", "--jobs", "1"]
    assert cli.main(run) == 0
    capsys.readouterr()
    assert cli.main(run) == 2
    assert "exists; give --force" in capsys.readouterr().err
    assert cli.main([*run, "--resume"]) == 0
    assert "0 computed, 2 reused" in capsys.readouterr().out
    assert cli.main([*run, "--resume", "--trials", "2000"]) == 0  # other settings: recomputed
    assert "2 computed, 0 reused" in capsys.readouterr().out
    (out / "tasks" / "paper" / "seed_0.json").write_text('{"format": 1, "seed"')  # torn by a crash
    assert cli.main([*run, "--resume", "--trials", "2000"]) == 0
    assert "1 computed, 1 reused" in capsys.readouterr().out
    (out / "study.json").unlink()  # a killed run leaves tasks but no study.json
    assert cli.main(run) == 2
    assert "--resume to keep them or --force" in capsys.readouterr().err
    assert cli.main([*run, "--force"]) == 0
    assert "2 computed, 0 reused" in capsys.readouterr().out


def test_pool_workers_and_this_process_share_the_thread_budget(tmp_path, monkeypatch):
    import numba

    import colony
    from colony.study import runner
    from tests.colony.study.thread_probe import probe

    monkeypatch.setattr(runner, "_run_settings", probe)  # pickled by name: the workers run it too
    tasks = [runner.Task("default", StudyConfig(seeds=(0, 1, 2, 3)), s) for s in range(4)]
    colony.set_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        summary = runner.run_tasks(tasks, tmp_path, jobs=2, progress=False)
        assert colony.get_threads() == min(2, numba.config.NUMBA_NUM_THREADS)  # this process's budget is back
    finally:
        colony.set_threads(None)
    seen = list(summary.results.values())
    here = [r for r in seen if r["pid"] == os.getpid()]
    there = [r for r in seen if r["pid"] != os.getpid()]
    assert here and there, "this process and one worker each ran tasks"
    assert {r["budget"] for r in seen} == {1}
    # The worker's numba team, OpenMP and BLAS were sized to its share before they loaded.
    assert {(r["team"], r["omp"], r["openblas"]) for r in there} == {(1, "1", "1")}


def test_a_failing_task_ends_the_run_with_its_error_and_no_thread_traceback(tmp_path, monkeypatch):
    import threading

    from colony.study import runner
    from tests.colony.study.thread_probe import fail_on_seed_zero

    monkeypatch.setattr(runner, "_run_settings", fail_on_seed_zero)
    uncaught = []
    monkeypatch.setattr(threading, "excepthook", lambda report: uncaught.append(report.exc_value))
    tasks = [runner.Task("default", StudyConfig(seeds=(0, 1, 2, 3)), s) for s in range(4)]
    with pytest.raises(ValueError, match="seed 0 fails on purpose"):
        runner.run_tasks(tasks, tmp_path, jobs=2, progress=False)
    # The tasks left behind in this process's thread finish, or never start, without an error of their own.
    for thread in threading.enumerate():
        if thread.name.startswith("colony-task-"):
            thread.join(30)
    assert uncaught == []


def live_processes(session):
    """Pids of the processes of ``session`` still running (zombies, already dead, are left out)."""
    from pathlib import Path

    alive = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == session and fields[0] != "Z":
            alive.append(int(stat.parent.name))
    return alive


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads the process table from /proc")
@pytest.mark.parametrize(("backend", "gap_s"), [("pool", 0.05), ("pool", 0.4), ("ray", 0.05)])
def test_ctrl_c_twice_during_a_run_stops_every_worker_with_130_and_resumable_tasks(tmp_path, backend, gap_s):
    from colony.study import task_file

    if backend == "ray":
        pytest.importorskip("ray")
    config = study_file(tmp_path, seeds="0-5", variants=False)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "colony.cli", "study", str(config), "--out", str(out), "--jobs", "2", "--quiet",
               *(["--ray"] if backend == "ray" else [])]
    # Every task but seed 0 waits for ever once done (held/sitecustomize.py, in the workers too), so the run
    # cannot end before the signals arrive, however loaded the machine.
    held = os.path.join(os.path.dirname(__file__), "held")
    environment = {**os.environ, "COLONY_TEST_HOLD": "1",
                   "PYTHONPATH": os.pathsep.join([held, *filter(None, [os.environ.get("PYTHONPATH")])])}
    # A session of its own, as a terminal's job: Ctrl-C reaches every process of it.
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True, env=environment)
    tasks = out / "tasks"
    deadline = time.monotonic() + 180
    while not list(tasks.glob("*/seed_*.json")) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.02)
    assert process.poll() is None, "the study should still be running"
    os.killpg(process.pid, signal.SIGINT)
    interrupted = time.monotonic()
    time.sleep(gap_s)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=120)
    stopped_s = time.monotonic() - interrupted
    assert process.returncode == 130, err
    assert err.strip().splitlines()[-1] == "colony study: interrupted" and "Traceback" not in err \
        and "Error" not in err and "resource_tracker" not in err and "leaked" not in err, err
    assert stopped_s < 30, f"{stopped_s:.1f} s to stop"  # 0.5 s (pool), 3 s (Ray) on an idle machine
    # multiprocessing's resource tracker leaves once it reads the end of its pipe; nothing else may stay
    deadline = time.monotonic() + 30
    while live_processes(process.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert live_processes(process.pid) == [], "a worker outlived the study"
    finished = sorted(tasks.glob("*/seed_*.json"))
    assert [path.name for path in finished] == ["seed_0.json"]  # the others were held: the run outlasted the signals
    config_read = StudyConfig(seeds=tuple(range(6)), **TINY)
    for path in finished:
        assert task_file.read(path, config_read, int(path.stem.split("_")[1]))[1] is None, path
    local = [part for part in command if part != "--ray"]  # the backend changes no result
    result = subprocess.run([*local, "--resume"], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    assert f"{6 - len(finished)} computed, {len(finished)} reused" in result.stdout
