import numpy as np
import pytest

from colony import cli
from colony.learning.dataset import load_dataset
from colony.control.mlp import MLPController


def test_record_train_and_render(tmp_path, capsys):
    data = tmp_path / "run.cds"
    assert cli.main(["record", "--out", str(data), "--steps", "30", "--robots", "5", "--size", "24"]) == 0
    assert len(load_dataset(data)) == 150
    weights = tmp_path / "net.npz"
    assert cli.main(["train", str(data), "--out", str(weights), "--trials", "20000", "--hidden", "5", "--quiet"]) == 0
    net = MLPController.load(weights)
    assert net.n_hidden == 5
    renders = tmp_path / "renders"
    args = ["render", "--out", str(renders), "--steps", "6", "--controller", str(weights), "--gif", "--size", "20"]
    assert cli.main(args) == 0
    assert (renders / "maze.png").exists() and (renders / "maze.gif").read_bytes()[:3] == b"GIF"
    out = capsys.readouterr().out
    assert "maze.png (the last frame: step 6 of 6" in out and "4 frames: steps 0 to 6, every 2" in out


def test_errors_are_messages_not_tracebacks(tmp_path, capsys):
    assert cli.main(["record", "--out", str(tmp_path / "x.cds"), "--world", "forest"]) == 2
    err = capsys.readouterr().err
    assert "unknown world 'forest'" in err and "Traceback" not in err
    assert cli.main(["train", str(tmp_path / "missing.cds"), "--out", str(tmp_path / "n.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["render", "--controller", "nonsense.npz", "--out", str(tmp_path)]) == 2
    assert "neither one of 'rule', 'random' nor an existing controller file" in capsys.readouterr().err


def test_training_uses_the_robot_the_data_was_recorded_with():
    import pytest

    from colony import ConfigError
    from colony.cli import recorded_robot

    assert recorded_robot({"robot": {"max_range": 8.0, "max_wheel_speed": 3.0}}).max_range == 8.0
    assert recorded_robot({}).max_range == 5.0
    parts = {"parts": [{"robot": {"max_range": 8.0}}, {"robot": {"max_range": 5.0}}]}
    with pytest.raises(ConfigError, match="different robots"):
        recorded_robot(parts)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["record", "--steps", "-3"], "argument --steps: must be an integer >= 1, got '-3'"),
        (["record", "--seed", "-1"], "argument --seed: must be an integer >= 0, got '-1'"),
        (["record", "--robots", "0"], "argument --robots: must be an integer >= 1"),
        (["render", "--seed", "-3"], "argument --seed: must be an integer >= 0"),
        (["reproduce", "--seed", "x"], "argument --seed: must be an integer >= 0, got 'x'"),
    ],
)
def test_bad_numbers_are_refused_before_anything_is_written(tmp_path, capsys, argv, message):
    out = tmp_path / "y.cds"
    with pytest.raises(SystemExit) as stop:
        cli.main([*argv, "--out", str(out)])
    assert stop.value.code == 2 and message in capsys.readouterr().err
    assert not out.exists()


def test_unusable_outputs_are_refused_before_the_work(tmp_path, capsys):
    data = tmp_path / "run.cds"
    assert cli.main(["record", "--out", str(data), "--steps", "3", "--robots", "2", "--size", "12"]) == 0
    missing = tmp_path / "absent" / "w.npz"
    assert cli.main(["train", str(data), "--out", str(missing), "--trials", "100", "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["train", str(data), "--out", str(tmp_path), "--trials", "100", "--quiet"]) == 2
    assert "is a folder" in capsys.readouterr().err
    a_file = tmp_path / "afile"
    a_file.write_text("keep me")
    assert cli.main(["render", "--out", str(a_file), "--steps", "1", "--size", "12"]) == 2
    assert cli.main(["reproduce", "--out", str(a_file), "--trials", "10", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("is a file; give a folder") == 2 and "Traceback" not in err
    assert a_file.read_text() == "keep me"


def record_args(out, *extra):
    return ["record", "--out", str(out), "--steps", "4", "--robots", "3", "--size", "12", *extra]


def test_an_existing_output_is_kept_unless_forced(tmp_path, capsys):
    data = tmp_path / "keep.cds"
    assert cli.main(record_args(data, "--steps", "20")) == 0
    before = data.read_bytes()
    assert cli.main(record_args(data)) == 2
    assert "keep.cds' exists; give --force to replace it" in capsys.readouterr().err
    assert data.read_bytes() == before
    weights = tmp_path / "net.npz"
    weights.write_bytes(b"an older network")
    assert cli.main(["train", str(data), "--out", str(weights), "--trials", "50", "--quiet"]) == 2
    assert weights.read_bytes() == b"an older network"
    renders = tmp_path / "renders"
    assert cli.main(["render", "--out", str(renders), "--steps", "1", "--size", "12"]) == 0
    png = (renders / "maze.png").read_bytes()
    assert cli.main(["render", "--out", str(renders), "--steps", "2", "--size", "12", "--seed", "3"]) == 2
    assert "maze.png' exists" in capsys.readouterr().err and (renders / "maze.png").read_bytes() == png
    assert cli.main(record_args(data, "--force")) == 0 and len(load_dataset(data)) == 12
    assert cli.main(["train", str(data), "--out", str(weights), "--trials", "50", "--quiet", "--force"]) == 0
    assert MLPController.load(weights).n_inputs == 7
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.cds", "net.npz", "renders"]  # no temporaries


def test_an_input_is_never_taken_as_the_output(tmp_path, capsys):
    data = tmp_path / "same.cds"
    assert cli.main(record_args(data)) == 0
    before = data.read_bytes()
    alias = tmp_path / "." / "same.cds"
    assert cli.main(["train", str(data), "--out", str(alias), "--trials", "50", "--quiet", "--force"]) == 2
    assert "is also an input" in capsys.readouterr().err and data.read_bytes() == before


def test_a_failed_run_leaves_the_old_output_and_the_recorded_rows(tmp_path, capsys, monkeypatch):
    from colony.control import rollout

    data = tmp_path / "keep.cds"
    assert cli.main(record_args(data, "--steps", "20")) == 0
    before = data.read_bytes()
    real_run = rollout.run

    def failing(*args, writer, **kwargs):
        real_run(*args, writer=writer, **kwargs)
        raise RuntimeError("the disk went away")

    monkeypatch.setattr(rollout, "run", failing)
    with pytest.raises(RuntimeError):
        cli.main(record_args(data, "--force"))
    assert data.read_bytes() == before  # renamed only on success
    kept = load_dataset(tmp_path / "keep.cds.part")  # the rows of the failed run stay loadable
    assert len(kept) == 12 and kept.metadata["complete"] is False
    assert cli.main(record_args(data, "--force")) == 2
    assert "keep.cds.part' exists: the rows of an earlier run" in capsys.readouterr().err


def test_ctrl_c_while_recording_leaves_the_complete_file(tmp_path, monkeypatch):
    from colony.control import rollout

    real_run = rollout.run

    def interrupted(*args, writer, **kwargs):
        real_run(*args, writer=writer, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(rollout, "run", interrupted)
    data = tmp_path / "stopped.cds"
    assert cli.main(record_args(data)) == 130
    loaded = load_dataset(data)
    assert len(loaded) == 12 and loaded.metadata["complete"] is True
    assert not (tmp_path / "stopped.cds.part").exists()


def test_a_failed_training_keeps_the_old_weights(tmp_path, monkeypatch, capsys):
    from colony.control import weights_file

    data = tmp_path / "run.cds"
    assert cli.main(record_args(data)) == 0
    weights = tmp_path / "net.npz"
    weights.write_bytes(b"an older network")

    def broken_savez(handle, **arrays):
        handle.write(b"half a network")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(weights_file.np, "savez", broken_savez)
    assert cli.main(["train", str(data), "--out", str(weights), "--trials", "50", "--quiet", "--force"]) == 2
    assert f"cannot write controller file {weights}: No space left on device" in capsys.readouterr().err
    assert weights.read_bytes() == b"an older network"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["net.npz", "run.cds"]


def test_train_says_when_a_recording_is_incomplete(tmp_path, capsys):
    data = tmp_path / "cut.cds"
    assert cli.main(record_args(data)) == 0
    data.write_bytes(data.read_bytes()[:-16])  # no footer: the recording did not end cleanly
    weights = tmp_path / "net.npz"
    assert cli.main(["train", str(data), "--out", str(weights), "--trials", "50", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"{data} is incomplete" in err and "12 rows" in err


def test_a_recording_given_as_the_controller_is_named_as_one(tmp_path, capsys):
    data = tmp_path / "run.cds"
    assert cli.main(record_args(data)) == 0
    assert cli.main(record_args(tmp_path / "again.cds", "--controller", str(data))) == 2
    err = capsys.readouterr().err
    assert "run.cds is a recording (.cds), not a weights file" in err and "allow_pickle" not in err


def test_a_killed_recording_leaves_its_flushed_rows_and_the_old_output(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    data = tmp_path / "keep.cds"
    assert cli.main(record_args(data)) == 0
    before = data.read_bytes()
    part = tmp_path / "keep.cds.part"
    argv = [sys.executable, "-m", "colony.cli", *record_args(data, "--steps", "10000000", "--force")]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (part.exists() and part.stat().st_size > 40_000):
            time.sleep(0.05)
        assert part.exists(), proc.stderr.read().decode() if proc.poll() is not None else "no .part file"
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    assert data.read_bytes() == before
    kept = load_dataset(part)
    assert len(kept) >= 300 and kept.metadata["complete"] is False
    np.testing.assert_array_equal(kept.robot[:6], [0, 1, 2, 0, 1, 2])


def test_a_step_count_beyond_what_a_recording_holds_is_a_message_not_a_traceback(tmp_path, capsys):
    out = tmp_path / "r.cds"
    with pytest.raises(SystemExit) as stop:
        cli.main(["record", "--out", str(out), "--steps", "99999999999999999999"])
    assert stop.value.code == 2
    assert "argument --steps: must be an integer from 1 to 4294967295, got '99999999999999999999'" in \
        capsys.readouterr().err
    assert cli.main(["record", "--out", str(out), "--steps", "4294967295"]) == 2
    err = capsys.readouterr().err
    assert "--steps 4294967295 of --robots 10 would need about 1.6 TiB of memory" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def integer_flags():
    """(command, flag, type) of every integer flag of every subcommand."""
    for command, sub in cli._parser()._subparsers._group_actions[0].choices.items():
        for action in sub._actions:
            if getattr(action.type, "__name__", None) == "integer":
                yield command, action.option_strings[0], action.type


@pytest.mark.parametrize(("command", "flag", "convert"), list(integer_flags()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_every_integer_flag_has_an_upper_bound(command, flag, convert):
    import argparse

    with pytest.raises(argparse.ArgumentTypeError, match=r"must be an integer from \d+ to \d+"):
        convert("1" + "0" * 20)


def test_a_second_run_on_the_same_output_file_is_refused_naming_the_first(tmp_path, capsys):
    from test_files import holder

    data = tmp_path / "run.cds"
    assert cli.main(["record", "--out", str(data), "--steps", "3", "--robots", "2", "--size", "12"]) == 0
    capsys.readouterr()
    for argv, target in [(["record", "--steps", "3", "--force"], tmp_path / "r.cds"),
                         (["train", str(data), "--trials", "100", "--quiet"], tmp_path / "w.npz"),
                         (["evolve", "--generations", "1", "--quiet"], tmp_path / "e.npz")]:
        first = holder(target)
        try:
            assert cli.main([*argv, "--out", str(target)]) == 2
            err = capsys.readouterr().err
            assert f"--out '{target}' is being written by another run: process {first.pid}" in err, err
        finally:
            first.stdin.close()
            first.wait(timeout=60)
        assert not target.exists()


def test_a_recording_that_fills_the_disk_names_its_file_and_keeps_the_rows_flushed(tmp_path):
    """The file-size limit of the process makes writes beyond 64 kB fail, as a full disk would."""
    import subprocess
    import sys
    import textwrap

    out = tmp_path / "r.cds"
    script = textwrap.dedent(f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (65536, 65536))
        from colony import cli
        sys.exit(cli.main(["record", "--out", {str(out)!r}, "--steps", "2000", "--size", "20"]))
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert result.returncode == 2, result.stderr
    assert f"colony record: error: cannot write '{out}.part': File too large" in result.stderr
    assert not out.exists()
    kept = load_dataset(tmp_path / "r.cds.part")
    from colony.learning.dataset import row_dtype

    row_bytes = row_dtype(7, 2, ("reward", "pose")).itemsize  # a simulated recording keeps rewards and poses
    assert kept.rewards is not None and kept.poses is not None and kept.metadata["complete"] is False
    assert 65536 // (2 * row_bytes) < len(kept) < 65536 // row_bytes  # the chunks flushed before the limit


@pytest.mark.parametrize("argv", [["evolve", "--out", "net.npz"], ["reproduce"], ["study", "s.toml"]])
def test_resume_and_force_together_are_refused_alike_by_every_command_that_reruns(tmp_path, capsys, argv, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text('seeds = "0"\n')
    assert cli.main([*argv, "--out", str(tmp_path / "out"), "--resume", "--force"]
                    if argv[0] != "evolve" else [*argv, "--resume", "--force"]) == 2
    assert "--resume keeps what an earlier run left" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "net.npz").exists()


def test_evolves_choices_and_defaults_are_the_configs(capsys):
    from colony.learning.evolution_config import EvolutionConfig, Fitness, Optimizer

    with pytest.raises(SystemExit):
        cli.main(["evolve", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--optimizer {" + ",".join(sorted(o.value for o in Optimizer)) + "}" in text
    assert "--fitness {" + ",".join(sorted(f.value for f in Fitness)) + "}" in text
    assert f"(default: {EvolutionConfig().generations})" in text and "--resume" in text and "--quiet" in text


def test_rerun_flags_refuse_resume_with_force_and_take_each_alone_with_help_that_says_so():
    import argparse

    from colony.commands.arguments import add_rerun_flags, check_rerun
    from colony.errors import ConfigError

    parser = argparse.ArgumentParser()
    add_rerun_flags(parser, resume="keep the finished tasks", force="replace an earlier run")
    for flags in ([], ["--resume"], ["--force"], ["--quiet", "--resume"]):
        check_rerun(parser.parse_args(flags), "tasks")  # none of these is refused
    with pytest.raises(ConfigError, match="--resume keeps what an earlier run left \\(tasks\\) and --force replaces it"):
        check_rerun(parser.parse_args(["--resume", "--force"]), "tasks")
    text = " ".join(parser.format_help().split())
    for line in ("--resume keep the finished tasks (default: off)", "--force replace an earlier run (default: off)",
                 "--quiet no progress bar (default: shown)"):
        assert line in text, text


def test_evolve_takes_extra_worlds_as_a_checked_comma_list(capsys):
    import argparse

    from colony.commands.evolve import _config, _world_list

    assert _world_list("aggregate, empty") == ["aggregate", "empty"]
    for bad in ("moon", "", ","):
        with pytest.raises(argparse.ArgumentTypeError, match="maze, aggregate, empty"):
            _world_list(bad)
    flags = dict(world=None, seed=None, optimizer=None, fitness="explore", generations=None, seconds=None,
                 config=None, robot_model=None, randomise=None)
    config = _config(argparse.Namespace(**flags, extra_worlds=["aggregate"]))
    assert config.extra_worlds == ("aggregate",) and config.fitness.value == "explore"
    assert _config(argparse.Namespace(**flags, extra_worlds=None)).extra_worlds == ()
    with pytest.raises(SystemExit):
        cli.main(["evolve", "--out", "n.npz", "--extra-worlds", "moon"])
    assert "--extra-worlds" in capsys.readouterr().err
