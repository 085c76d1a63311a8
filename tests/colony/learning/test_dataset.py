import json
import struct
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import colony
from colony import DatasetError, make_world, random_poses
from colony.control.controllers import RuleController
from colony.learning.dataset import FORMAT_VERSION, Dataset, DatasetWriter, load_dataset, row_dtype, write_dataset
from colony.control.rollout import run, run_env
from colony.learning.recording import recording_metadata

META = {"source": "sim", "num_sensors": 7, "num_actions": 2, "world": "maze", "seed": 1}


def rows(n, offset=0.0):
    rng = np.random.default_rng(n)
    return rng.uniform(0, 5, (n, 7)).astype(np.float32) + offset, rng.uniform(-2, 2, (n, 2)).astype(np.float32)


def test_recording_a_run_keeps_every_robot_and_step(tmp_path):
    world = make_world("maze", 30, seed=0)
    poses = random_poses(world, 10, np.random.default_rng(0))
    spec = colony.RobotSpec()
    rule = RuleController()
    path = tmp_path / "run.cds"
    with DatasetWriter(path, recording_metadata(world, rule, spec, seed=0)) as writer:
        trajectory = run(world, rule, poses, 50, spec, writer=writer)
    data = load_dataset(path)
    assert len(data) == 500
    assert data.observations.shape == (500, 7) and data.actions.shape == (500, 2)
    assert data.X is data.observations and data.Y is data.actions
    np.testing.assert_array_equal(data.robot, np.tile(np.arange(10), 50))
    np.testing.assert_array_equal(data.step, np.repeat(np.arange(50), 10))
    np.testing.assert_array_equal(data.actions.reshape(50, 10, 2), trajectory.actions)
    # The recorded actions are what the rule controller makes of the recorded observations.
    np.testing.assert_allclose(rule.act(data.observations), data.actions)
    meta = data.metadata
    assert meta["source"] == "sim" and meta["world"] == "maze" and meta["seed"] == 0
    assert meta["controller"] == "RuleController" and meta["controller_params"]["threshold"] == rule.threshold
    assert meta["format_version"] == FORMAT_VERSION and meta["complete"] is True
    assert colony.World.from_text(meta["world_map"]) == world


def test_recording_through_the_env_dict_api(tmp_path):
    env = colony.parallel_env(world="empty", num_robots=3, max_cycles=20)
    env.reset(seed=0)
    path = tmp_path / "env.cds"
    meta = recording_metadata(env.world, RuleController(), env.robot, seed=0)
    with DatasetWriter(path, meta) as writer:
        run_env(env, RuleController(), seed=0, writer=writer)
    data = load_dataset(path)
    assert len(data) == 60 and set(data.robot.tolist()) == {0, 1, 2}


def test_concatenate_several_recordings(tmp_path):
    paths = []
    for i in range(3):
        obs, act = rows(10 + i)
        paths.append(tmp_path / f"{i}.cds")
        with DatasetWriter(paths[-1], {**META, "seed": i}) as writer:
            writer.append(obs, act, np.arange(len(obs)) % 4, np.arange(len(obs)))
    data = load_dataset(paths)
    assert len(data) == 33
    assert [p["seed"] for p in data.metadata["parts"]] == [0, 1, 2]


def test_invalid_rows_are_kept_as_nan_and_left_out_of_training(tmp_path):
    obs, act = rows(6)
    obs[2] = np.nan
    valid = np.array([True, True, False, True, False, True])
    path = tmp_path / "hw.cds"
    with DatasetWriter(path, {**META, "source": "hardware"}) as writer:
        writer.append(obs, act, np.arange(6), 0, valid)
    data = load_dataset(path)
    assert np.isnan(data.observations[2]).all()
    assert data.valid.tolist() == valid.tolist()
    x, y = data.training_arrays()
    np.testing.assert_array_equal(x, obs[valid])


def test_interrupted_file_loads_up_to_the_last_whole_chunk(tmp_path):
    path = tmp_path / "cut.cds"
    writer = DatasetWriter(path, META)
    for i in range(4):
        obs, act = rows(5, offset=i)
        writer.append(obs, act, np.arange(5), i)
    writer.abort()  # no footer: the process "died". Cut the last chunk in half as a power loss would.
    size = path.stat().st_size
    chunk = 12 + 5 * row_dtype(7, 2).itemsize + 4
    with open(path, "r+b") as handle:
        handle.truncate(size - chunk // 2)
    data = load_dataset(path)
    assert len(data) == 15 and data.metadata["complete"] is False
    np.testing.assert_array_equal(np.unique(data.step), [0, 1, 2])


def chunked_file(path, chunks=3, close=True):
    writer = DatasetWriter(path, META)
    for i in range(chunks):
        obs, act = rows(4)
        writer.append(obs, act, 0, i)
    if close:
        writer.close()
    else:
        writer.abort()  # the process died: no footer
    return path


CHUNK_BYTES = 20 + 4 * row_dtype(7, 2).itemsize + 4
FOOTER_BYTES = 24


def test_damage_in_the_middle_is_an_error_not_silent_loss(tmp_path):
    path = chunked_file(tmp_path / "flip.cds")
    raw = bytearray(path.read_bytes())
    raw[-FOOTER_BYTES - CHUNK_BYTES - 10] ^= 0x01  # inside the second chunk's payload
    path.write_bytes(bytes(raw))
    with pytest.raises(DatasetError, match=r"damaged chunk .*\(4 rows before it are intact\)"):
        load_dataset(path)


def test_a_torn_last_chunk_loads_as_incomplete(tmp_path):
    path = chunked_file(tmp_path / "torn.cds", close=False)
    raw = bytearray(path.read_bytes())
    raw[-10] ^= 0x01  # the last write was torn
    path.write_bytes(bytes(raw))
    data = load_dataset(path)
    assert len(data) == 8 and data.metadata["complete"] is False


@pytest.mark.parametrize("cut", [1, 3, 4, 8, 12, 15, 16])
def test_a_torn_footer_loads_every_chunk_as_incomplete(tmp_path, cut):
    path = chunked_file(tmp_path / "footer.cds")
    path.write_bytes(path.read_bytes()[:-cut])
    data = load_dataset(path)
    assert len(data) == 12 and data.metadata["complete"] is False

def test_a_removed_last_chunk_is_caught_by_the_footer(tmp_path):
    path = chunked_file(tmp_path / "cut.cds")
    raw = path.read_bytes()
    footer = raw[-FOOTER_BYTES:]
    path.write_bytes(raw[: -FOOTER_BYTES - CHUNK_BYTES] + footer)
    data = load_dataset(path)
    assert len(data) == 8 and data.metadata["complete"] is False
    assert "closes 3 chunks but follows 2: chunks are missing before it" in data.metadata["incomplete"]


def test_a_run_that_raised_is_not_marked_complete(tmp_path):
    path = tmp_path / "crash.cds"
    with pytest.raises(RuntimeError):
        with DatasetWriter(path, META) as writer:
            writer.append(*rows(3), 0, 0)
            raise RuntimeError("link lost")
    data = load_dataset(path)
    assert len(data) == 3 and data.metadata["complete"] is False
    with pytest.raises(KeyboardInterrupt):
        with DatasetWriter(tmp_path / "stopped.cds", META) as writer:
            writer.append(*rows(3), 0, 0)
            raise KeyboardInterrupt
    assert load_dataset(tmp_path / "stopped.cds").metadata["complete"] is True


def test_robot_ids_and_steps_never_wrap(tmp_path):
    with DatasetWriter(tmp_path / "big.cds", META) as writer:
        obs, act = rows(3)
        writer.append(obs, act, [0, 70_000, 99_999], [0, 1, 2**32 - 1])
        with pytest.raises(DatasetError, match="robot values"):
            writer.append(obs, act, [0, -1, 2], 0)
        with pytest.raises(DatasetError, match="step values"):
            writer.append(obs, act, 0, [0, 1, 2**32])
    data = load_dataset(tmp_path / "big.cds")
    assert data.robot.tolist() == [0, 70_000, 99_999] and data.step.tolist() == [0, 1, 2**32 - 1]


def test_concatenated_recordings_can_be_written_and_traced(tmp_path):
    parts = []
    for i, source in enumerate(("sim", "hardware")):
        obs, act = rows(5 + i)
        parts.append(Dataset(obs, act, np.zeros(len(obs), np.int32), np.arange(len(obs)),
                             np.ones(len(obs), bool), {**META, "source": source}))
    joined = Dataset.concatenate(parts)
    assert joined.metadata["source"] == "mixed" and joined.metadata["part_rows"] == [5, 6]
    again = load_dataset(write_dataset(tmp_path / "joined.cds", joined))
    assert len(again) == 11 and again.metadata["parts"][1]["source"] == "hardware"


def test_wrong_files_are_refused(tmp_path):
    with pytest.raises(DatasetError, match="does not exist"):
        load_dataset(tmp_path / "none.cds")
    other = tmp_path / "other.cds"
    other.write_bytes(b"PK\x03\x04 not ours")
    with pytest.raises(DatasetError, match="not a colony dataset"):
        load_dataset(other)
    good = tmp_path / "good.cds"
    with DatasetWriter(good, META):
        pass
    raw = bytearray(good.read_bytes())
    raw[8:10] = struct.pack("<H", 99)
    (meta_len,) = struct.unpack_from("<I", raw, 10)
    end = 14 + meta_len
    raw[end : end + 4] = struct.pack("<I", zlib.crc32(bytes(raw[:end])))
    future = tmp_path / "future.cds"
    future.write_bytes(bytes(raw))
    with pytest.raises(DatasetError, match="version 99"):
        load_dataset(future)
    raw = bytearray(good.read_bytes())
    raw[20] ^= 0xFF
    damaged = tmp_path / "damaged.cds"
    damaged.write_bytes(bytes(raw))
    with pytest.raises(DatasetError, match="header is damaged"):
        load_dataset(damaged)


def test_writer_validates_metadata_and_rows(tmp_path):
    with pytest.raises(DatasetError, match="lacks"):
        DatasetWriter(tmp_path / "a.cds", {"source": "sim"})
    with pytest.raises(DatasetError, match="JSON"):
        DatasetWriter(tmp_path / "b.cds", {**META, "bad": object()})
    with DatasetWriter(tmp_path / "c.cds", META) as writer:
        with pytest.raises(DatasetError, match="layout"):
            writer.append(np.zeros((3, 6)), np.zeros((3, 2)), 0, 0)
    with pytest.raises(DatasetError, match="closed"):
        writer.append(np.zeros((1, 7)), np.zeros((1, 2)), 0, 0)
    writer.close()  # closing twice is harmless


def test_write_dataset_round_trip(tmp_path):
    obs, act = rows(9)
    original = Dataset(obs, act, np.arange(9, dtype=np.int32), np.zeros(9, dtype=np.int64),
                       np.ones(9, dtype=bool), META)
    loaded = load_dataset(write_dataset(tmp_path / "w.cds", original))
    np.testing.assert_array_equal(loaded.observations, obs)
    assert json.loads(json.dumps(loaded.metadata))["world"] == "maze"


def test_an_interrupt_during_fsync_still_leaves_a_consistent_file(tmp_path, monkeypatch):
    import os

    path = tmp_path / "sync.cds"
    calls, fsync = [], os.fsync

    def interrupted(fd):
        fsync(fd)
        calls.append(fd)
        if len(calls) == 3:  # the header, the first chunk, then Ctrl-C arrives during the second
            raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        with DatasetWriter(path, META, fsync=True) as writer:
            for i in range(3):
                obs, act = rows(4)
                writer.append(obs, act, 0, i)
    data = load_dataset(path)
    assert data.metadata["complete"] is True and len(data) == 8


# A chunk is b"CHNK", u32 index, u32 previous CRC, u32 row count, u32 payload length, payload,
# u32 CRC; the header ends where the first chunk's magic starts.
LENGTH = 16
"""Where a chunk's payload length is, from its magic."""


def chunk_offsets(raw):
    offsets, at = [], raw.index(b"CHNK")
    while raw[at : at + 4] == b"CHNK":
        offsets.append(at)
        rows_in, size = struct.unpack_from("<II", raw, at + LENGTH - 4)
        at += 20 + size + 4
    return offsets


def test_a_length_claiming_more_than_the_file_holds_is_damage_when_chunks_follow(tmp_path):
    path = chunked_file(tmp_path / "length.cds", chunks=5)
    raw = bytearray(path.read_bytes())
    second = chunk_offsets(raw)[1]
    raw[second + LENGTH + 3] ^= 0x10  # the payload length now claims ~256 MB
    path.write_bytes(bytes(raw))
    with pytest.raises(DatasetError, match=rf"chunk 2 at byte {second}.*12 rows follow it") as caught:
        load_dataset(path)
    assert "4 rows before it" in str(caught.value)


def test_damage_to_the_last_chunk_before_the_footer_is_not_a_torn_tail(tmp_path):
    path = chunked_file(tmp_path / "last.cds", chunks=3)
    raw = bytearray(path.read_bytes())
    last = chunk_offsets(raw)[-1]
    raw[last + LENGTH + 2] ^= 0x01
    path.write_bytes(bytes(raw))
    with pytest.raises(DatasetError, match=rf"chunk 3 at byte {last}.*0 rows follow it.*footer"):
        load_dataset(path)


def test_a_torn_tail_after_a_bad_length_still_loads_as_incomplete(tmp_path):
    path = chunked_file(tmp_path / "tail.cds", chunks=3, close=False)
    raw = bytearray(path.read_bytes())
    last = chunk_offsets(raw)[-1]
    raw[last + LENGTH + 3] ^= 0x01  # nothing valid follows: a torn tail, as a crash leaves
    path.write_bytes(bytes(raw))
    data = load_dataset(path)
    assert len(data) == 8 and data.metadata["complete"] is False


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(chunk=st.integers(0, 3), byte=st.integers(4, 19), bit=st.integers(0, 7))
def test_one_flipped_bit_in_a_chunk_count_or_length_never_loses_rows_silently(tmp_path, chunk, byte, bit):
    path = tmp_path / "flips.cds"
    if not path.exists():
        chunked_file(path, chunks=4)
    raw = bytearray(path.read_bytes())
    raw[chunk_offsets(raw)[chunk] + byte] ^= 1 << bit
    damaged = tmp_path / "damaged.cds"
    damaged.write_bytes(bytes(raw))
    try:
        data = load_dataset(damaged)
    except DatasetError as err:
        assert f"chunk {chunk + 1} at byte" in str(err)
    else:  # pragma: no cover - a flip the format cannot notice would have to keep every row
        assert len(data) == 16 and data.metadata["complete"] is True


def test_robot_ids_above_2_31_load_as_written(tmp_path):
    ids = [9, 2**31 - 1, 2**31, 2**32 - 1]
    with DatasetWriter(tmp_path / "ids.cds", META) as writer:
        obs, act = rows(4)
        writer.append(obs, act, ids, 0)
    data = load_dataset(tmp_path / "ids.cds")
    assert data.robot.tolist() == ids and data.robot.dtype == np.int64


def test_a_staged_writer_replaces_the_file_only_when_it_closes(tmp_path):
    path = tmp_path / "out.cds"
    path.write_bytes(b"an older recording")
    part = tmp_path / "out.cds.part"
    with DatasetWriter(path, META, staged=True) as writer:
        writer.append(*rows(3), 0, 0)
        assert path.read_bytes() == b"an older recording"
        assert len(load_dataset(part)) == 3  # flushed rows are loadable while the run goes on (SIGKILL)
    assert len(load_dataset(path)) == 3 and not part.exists()
    with pytest.raises(RuntimeError):
        with DatasetWriter(path, META, staged=True) as writer:
            writer.append(*rows(5), 0, 0)
            raise RuntimeError("link lost")
    assert len(load_dataset(path)) == 3 and load_dataset(part).metadata["complete"] is False
    with pytest.raises(DatasetError, match="earlier run that did not finish"):
        DatasetWriter(path, META, staged=True)
    assert len(load_dataset(part)) == 5  # never overwritten


def rechain(raw: bytes) -> bytes:
    """A version-3 file with every chunk's previous CRC, its own CRC and the footer made to match, in file order."""
    from cds_bytes import rechain as chained

    return chained(raw)


def with_metadata(source, target, text: bytes):
    """``source`` with its metadata replaced by ``text`` and every checksum made to match (an attacker's edit)."""
    raw = source.read_bytes()
    (meta_len,) = struct.unpack_from("<I", raw, 10)
    head = raw[:8] + struct.pack("<HI", FORMAT_VERSION, len(text)) + text
    target.write_bytes(rechain(head + struct.pack("<I", zlib.crc32(head)) + raw[14 + meta_len + 4 :]))
    return target


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "good.cds"
    with DatasetWriter(path, META) as writer:
        for n in (3, 4):
            writer.append(*rows(n), np.arange(n), n)
    return path


@pytest.mark.parametrize(("text", "message"), [
    (b'{"source": "sim", "num_sensors": Infinity, "num_actions": 2}', "num_sensors = inf: allowed is an integer"),
    (b'{"source": "sim", "num_sensors": 1000000000, "num_actions": 2}', "num_sensors = 1000000000: allowed"),
    (b'{"source": "sim", "num_sensors": -7, "num_actions": 2}', "num_sensors = -7"),
    (b'{"source": "sim", "num_sensors": 7.0, "num_actions": 2}', "num_sensors = 7.0"),
    (b'{"source": "sim", "num_sensors": 7}', "metadata lacks num_actions"),
    (b'[7, 2]', "metadata is a list, not a table"),
    (b'[' * 100_000 + b']' * 100_000, "metadata is not valid JSON"),
    (b'{"source": "sim\xff", "num_sensors": 7, "num_actions": 2}', r"not UTF-8 text: byte 0xff at offset 15 \(line 1"),
])
def test_metadata_that_cannot_describe_the_rows_is_refused(tmp_path, recording, text, message):
    bad = with_metadata(recording, tmp_path / "bad.cds", text)
    with pytest.raises(DatasetError, match=rf"bad.cds.*{message}"):
        load_dataset(bad)


def test_mutated_metadata_is_refused_or_loads_the_same_rows(tmp_path, recording):
    """Seeded mutations of the metadata (its checksum made to match, so every one reaches the parser)."""
    from mutation import Mutator, fuzz_files

    expected = load_dataset(recording)
    meta = json.dumps({**META, "robot": {"max_range": 5.0}, "controller_params": {"threshold": 10.0}}).encode()
    tokens = (b"Infinity", b"NaN", b"-Infinity", b"1e999", b"1000000000", b"-1", b"[" * 50, b"{}", b"null", b"true",
              b'"num_sensors": Infinity, ', b'"num_actions": 1e999, ', b'"num_sensors": 7.5, ', b"[" * 5000,
              b'"num_sensors": [], ', b"\xff", b"\xed\xa0\x80", b"7.5")

    def check(loaded, data):
        np.testing.assert_array_equal(loaded.observations, expected.observations)
        np.testing.assert_array_equal(loaded.actions, expected.actions)
        np.testing.assert_array_equal(loaded.step, expected.step)

    outcome = fuzz_files(load_dataset, meta, tmp_path, ".cds", count=5000, mutator=Mutator(9, tokens),
                         write=lambda path, data: with_metadata(recording, path, data), allowed=DatasetError,
                         check=check)
    print(f"recording metadata: {outcome}")
    assert outcome.escapes == [], outcome.escapes[:5]
    assert outcome.accepted > 150 and outcome.refused > 1000
