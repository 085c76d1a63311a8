"""Sizes the machine cannot hold are refused up front, saying how much they would need."""

import numpy as np
import pytest

import colony
from colony import ConfigError, memory
from colony import cli

GIB = 2**30


@pytest.fixture
def eight_gib(monkeypatch):
    """A machine with 8 GiB, whatever this one has."""
    monkeypatch.setattr(memory, "machine_memory", lambda: 8 * GIB)


def test_the_machine_memory_is_known():
    assert memory.machine_memory() > 2**27  # more than 128 MiB on any machine that runs the tests


def test_a_size_beyond_the_machine_says_what_it_would_need(eight_gib):
    memory.check_memory(7 * GIB, "a small thing")
    with pytest.raises(ConfigError, match=r"a big thing would need about 9.0 GiB of memory; this machine has 8.0 GiB"):
        memory.check_memory(9 * GIB, "a big thing")


def test_a_huge_world_is_refused_before_it_is_allocated(eight_gib):
    with pytest.raises(ConfigError, match=r"a 100000x100000-cell world would need about 447.0 GiB"):
        colony.parallel_env(world_size=100_000)
    with pytest.raises(ConfigError, match="world would need"):
        colony.make_world("maze", 100_000)


def test_huge_swarms_are_refused_before_they_are_allocated(eight_gib):
    world = colony.make_world("empty", 10)
    with pytest.raises(ConfigError, match=r"1000000000 robots would need about .* GiB"):
        colony.random_poses(world, 10**9, np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"100000000 agents would need"):
        colony.parallel_env(world="empty", num_robots=10**8)


def test_commands_refuse_sizes_beyond_the_machine(eight_gib, tmp_path, capsys, monkeypatch):
    data = tmp_path / "run.cds"
    assert cli.main(["record", "--out", str(data), "--robots", "1000000000", "--size", "12"]) == 2
    assert "--robots 1000000000 would need about" in capsys.readouterr().err and not data.exists()
    assert cli.main(["record", "--out", str(data), "--steps", "3", "--robots", "2", "--size", "12"]) == 0
    weights = tmp_path / "net.npz"
    assert cli.main(["train", str(data), "--out", str(weights), "--hidden", "1000000000", "--quiet"]) == 2
    assert "hidden = 1000000000: allowed is an integer from 1 to 1000" in capsys.readouterr().err  # its bound
    monkeypatch.setattr(memory, "machine_memory", lambda: 64 * 1024)  # a network within the bound, too big here
    assert cli.main(["train", str(data), "--out", str(weights), "--hidden", "1000", "--quiet"]) == 2
    assert "network of 1000 hidden units on 6 rows would need about" in capsys.readouterr().err
    assert not weights.exists()


def test_the_address_space_limit_counts_when_it_is_below_the_machine(monkeypatch, eight_gib):
    mapped = memory._mapped()
    monkeypatch.setattr(memory.resource, "getrlimit", lambda which: (mapped + GIB, memory.resource.RLIM_INFINITY))
    limit = memory.memory_limit()
    assert limit.source == "the address-space limit (ulimit -v) leaves"
    assert 0.9 * GIB < limit.nbytes <= GIB
    with pytest.raises(ConfigError, match=r"would need about 2.0 GiB of memory; the address-space limit "
                                          r"\(ulimit -v\) leaves 1.0 GiB"):
        memory.check_memory(2 * GIB, "a middling thing")


def _cgroup(tmp_path, files):
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    return tmp_path


@pytest.mark.parametrize("files, left", [
    ({"memory.max": f"{3 * GIB}\n", "memory.current": f"{GIB}\n"}, 2 * GIB),  # cgroup v2
    ({"memory.max": "max\n", "memory.current": f"{GIB}\n"}, None),
    ({"memory/memory.limit_in_bytes": f"{4 * GIB}\n", "memory/memory.usage_in_bytes": f"{GIB}\n"}, 3 * GIB),  # v1
    ({"memory/memory.limit_in_bytes": f"{2**63 - 4096}\n"}, None),  # v1's "no limit"
])
def test_the_cgroup_limit_is_what_it_leaves_beside_its_use(tmp_path, files, left):
    assert memory.cgroup_memory_left(_cgroup(tmp_path, files)) == left


def test_the_smallest_limit_wins_and_is_named(monkeypatch, tmp_path, eight_gib):
    monkeypatch.setattr(memory, "CGROUP_ROOT", _cgroup(tmp_path, {"memory.max": f"{GIB}", "memory.current": "0"}))
    assert memory.memory_limit() == memory.Limit(GIB, "the cgroup's memory limit (memory.max) leaves")


def test_render_refuses_a_huge_picture_before_drawing_a_frame(monkeypatch, tmp_path, capsys, eight_gib):
    from colony.sim import render

    size = 700  # 8400 x 8400 pixels, 202 MiB a frame
    (tmp_path / "big.txt").write_text("\n".join(["#" * size] + ["#" + "." * (size - 2) + "#"] * (size - 2)
                                                + ["#" * size]) + "\n")
    drawn = []
    monkeypatch.setattr(render, "draw_frame", lambda *a, **k: drawn.append(1))
    assert cli.main(["render", "--world", str(tmp_path / "big.txt"), "--robots", "1", "--steps", "100",
                     "--out", str(tmp_path / "out")]) == 2
    assert "52 frames of 8400x8400 pixels would need about 11." in capsys.readouterr().err
    assert drawn == [] and not (tmp_path / "out" / "big.png").exists()


def test_a_frame_too_large_to_draw_is_refused_by_the_drawing_itself(eight_gib):
    from colony.sim import render

    world = colony.World(np.zeros((3000, 3000), dtype=bool))
    with pytest.raises(ConfigError, match=r"a 36000x36000-pixel picture of a 3000x3000-cell world would need"):
        render.draw_frame(world)


def test_record_counts_the_rows_it_writes_before_allocating(eight_gib, tmp_path, capsys):
    data = tmp_path / "run.cds"
    assert cli.main(["record", "--out", str(data), "--robots", "20000000", "--steps", "2", "--size", "12"]) == 2
    assert "--steps 2 of --robots 20000000 would need about 9." in capsys.readouterr().err and not data.exists()


def test_a_memory_error_no_estimate_foresaw_is_one_line(monkeypatch, tmp_path, capsys):
    from colony.commands import train

    def run(args):
        raise MemoryError("Unable to allocate 367. MiB for an array with shape (5000000,)\nand more")
    monkeypatch.setattr(train, "run", run)
    assert cli.main(["train", "x.cds", "--out", str(tmp_path / "w.npz")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("colony train: error: out of memory: Unable to allocate 367. MiB")
    assert "use smaller sizes" in err


def test_under_ulimit_v_a_large_recording_is_one_line_before_allocating(tmp_path):
    import resource
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (2_000_000 * 1024, resource.RLIM_INFINITY))

    out = tmp_path / "o.cds"
    done = subprocess.run([sys.executable, "-m", "colony.cli", "record", "--robots", "5000000", "--steps", "2",
                           "--out", str(out)], preexec_fn=limit, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1
    assert "the address-space limit (ulimit -v) leaves" in done.stderr
    assert not out.exists() and not out.with_name("o.cds.part").exists()


def test_the_address_space_already_mapped_is_what_proc_says():
    from pathlib import Path
    import os

    pages = int(Path("/proc/self/statm").read_text().split()[0])
    assert abs(memory._mapped() - pages * os.sysconf("SC_PAGE_SIZE")) < 64 * 2**20
    assert memory._mapped() > 2**24  # an interpreter with numpy maps more than 16 MiB


def test_out_of_memory_is_one_line_saying_what_to_do():
    assert str(memory.out_of_memory(MemoryError())) == (
        "out of memory; use smaller sizes (fewer robots, steps or frames, a smaller world) or raise the memory limit")
    assert str(memory.out_of_memory(MemoryError("Unable to allocate 3 GiB\nmore"))).startswith(
        "out of memory: Unable to allocate 3 GiB; use smaller sizes")


@pytest.mark.parametrize("membership, files, left", [
    ("0::/jobs/run7\n", {"jobs/run7/memory.max": f"{4 * GIB}", "jobs/run7/memory.current": f"{GIB}",
                         "jobs/memory.max": f"{2 * GIB}", "jobs/memory.current": f"{GIB // 2}"}, GIB + GIB // 2),
    ("0::/jobs/run7\n", {"jobs/run7/memory.max": "max", "jobs/memory.max": f"{2 * GIB}"}, 2 * GIB),
    ("4:memory:/slice/job\n1:cpu:/other\n", {"memory/slice/job/memory.limit_in_bytes": f"{3 * GIB}",
                                             "memory/slice/job/memory.usage_in_bytes": f"{GIB}"}, 2 * GIB),
    ("4:cpu,memory:/slice/job\n", {"memory/slice/memory.limit_in_bytes": f"{GIB}"}, GIB),
    ("1:cpu:/slice/job\n", {"cpu/slice/job/memory.limit_in_bytes": f"{GIB}"}, None),  # not the memory controller
    ("0::/jobs/run7\n", {"memory.max": f"{5 * GIB}", "memory.current": f"{4 * GIB}",
                         "jobs/run7/memory.max": f"{3 * GIB}"}, GIB),  # the root's own limit counts too
])
def test_the_cgroup_limit_is_the_smallest_room_in_the_group_and_its_parents(tmp_path, membership, files, left):
    assert memory.cgroup_memory_left(_cgroup(tmp_path, files), membership) == left
