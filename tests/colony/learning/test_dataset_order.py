"""Recordings keep their order (format version 3): a chunk reordered, duplicated, dropped or taken from
another recording is found where it breaks the chain; the rows before it load, marked incomplete
with the reason, and nothing after it is taken as if in order."""

from __future__ import annotations

import numpy as np
import pytest
from cds_bytes import join, split
from mutation import SCALE

from colony import cli
from colony.learning.dataset import DatasetWriter, load_dataset, row_dtype

META = {"source": "sim", "num_sensors": 7, "num_actions": 2}
ROWS = 5
"""Rows per chunk; chunk k holds step k."""
CHUNK = 20 + ROWS * row_dtype(7, 2).itemsize + 4
"""Bytes of one chunk (both recordings' metadata have the same length, so their chunks start at the same bytes)."""


def recording(path, chunks=6, seed=0):
    rng = np.random.default_rng(seed)
    with DatasetWriter(path, META) as writer:
        for step in range(chunks):
            writer.append(rng.uniform(0, 5, (ROWS, 7)), rng.uniform(-2, 2, (ROWS, 2)), np.arange(ROWS), step)
    return path


def loaded_prefix(data, intact):
    """The loaded rows are chunks 0 .. intact-1, in order."""
    assert len(data) == intact * ROWS
    np.testing.assert_array_equal(data.step, np.repeat(np.arange(intact), ROWS))


@pytest.mark.parametrize("order, footer, intact, reason", [
    ([0, 2, 1, 3, 4, 5], True, 1, "found chunk 2 where chunk 1 belongs"),
    ([0, 1, 2, 3, 5, 4], False, 4, "found chunk 5 where chunk 4 belongs"),
    ([0, 1, 2, 2, 3, 4, 5], False, 3, "found chunk 2 where chunk 3 belongs"),  # duplicated, footer removed
    ([0, 1, 3, 4, 5], False, 2, "found chunk 3 where chunk 2 belongs"),  # missing middle, footer removed
    ([0, 1, 3, 4, 5], True, 2, "found chunk 3 where chunk 2 belongs"),
    ([1, 0, 2, 3, 4, 5], True, 0, "found chunk 1 where chunk 0 belongs"),
])
def test_a_chunk_out_of_order_ends_the_rows_taken_and_says_why(tmp_path, order, footer, intact, reason):
    header, chunks, _ = split(recording(tmp_path / "a.cds").read_bytes())
    (tmp_path / "b.cds").write_bytes(join(header, [chunks[k] for k in order], footer=footer))
    data = load_dataset(tmp_path / "b.cds")
    assert data.metadata["complete"] is False and reason in data.metadata["incomplete"]
    assert f"the {intact * ROWS} rows before it are loaded, nothing after it" in data.metadata["incomplete"]
    loaded_prefix(data, intact)


def test_a_chunk_from_another_recording_with_the_right_index_is_found(tmp_path):
    ours = recording(tmp_path / "a.cds").read_bytes()
    theirs = recording(tmp_path / "other.cds", seed=1).read_bytes()
    starts = [ours.index(b"CHNK")]
    while ours[starts[-1] : starts[-1] + 4] == b"CHNK":
        starts.append(starts[-1] + CHUNK)
    # their chunk 3, bytes as their writer chained it (to their chunk 2), in place of ours
    (tmp_path / "b.cds").write_bytes(ours[: starts[3]] + theirs[starts[3] : starts[4]] + ours[starts[4] :])
    data = load_dataset(tmp_path / "b.cds")
    assert "found chunk 3 that does not follow chunk 2 (from another recording?)" in data.metadata["incomplete"]
    loaded_prefix(data, 3)


def test_a_dropped_last_chunk_under_the_original_footer_is_found(tmp_path):
    raw = recording(tmp_path / "a.cds").read_bytes()
    header, chunks, footer = split(raw)
    (tmp_path / "b.cds").write_bytes(join(header, chunks[:-1], footer=False) + footer)
    data = load_dataset(tmp_path / "b.cds")
    assert "closes 6 chunks but follows 5: chunks are missing before it" in data.metadata["incomplete"]
    loaded_prefix(data, 5)


def test_train_on_a_reordered_recording_says_what_it_used(tmp_path, capsys):
    header, chunks, _ = split(recording(tmp_path / "a.cds").read_bytes())
    (tmp_path / "b.cds").write_bytes(join(header, [chunks[k] for k in (0, 1, 3, 2, 4, 5)]))
    assert cli.main(["train", str(tmp_path / "b.cds"), "--out", str(tmp_path / "w.npz"), "--trials", "10",
                     "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "warning: " in captured.err and "found chunk 3 where chunk 2 belongs" in captured.err
    assert "trained on 10 rows" in captured.out


def test_seeded_shuffles_duplicates_and_drops_never_load_rows_out_of_order(tmp_path):
    """Any edit of the chunk sequence (checksums recomputed, footer kept or not) loads a true prefix."""
    header, chunks, _ = split(recording(tmp_path / "a.cds", chunks=8).read_bytes())
    rng = np.random.default_rng(25)
    changed = 0
    for trial in range(200 * SCALE):
        order = list(range(8))
        kind = trial % 3
        if kind == 0:
            order = list(rng.permutation(8))
        elif kind == 1:
            at = int(rng.integers(8))
            order.insert(at, order[int(rng.integers(8))])
        else:
            del order[int(rng.integers(8))]
        path = tmp_path / "edited.cds"
        footer = bool(rng.integers(2))
        path.write_bytes(join(header, [chunks[k] for k in order], footer=footer))
        data = load_dataset(path)
        intact = min(next((i for i, k in enumerate(order) if k != i), len(order)), 8)
        if order[:intact] != order:  # a chunk out of place: found, whatever the footer says
            changed += 1
            assert data.metadata["complete"] is False and "where chunk" in data.metadata["incomplete"], order
        else:  # a true prefix, closed by a footer forged to match or by none: nothing out of order to find
            assert data.metadata["complete"] is footer, order
        loaded_prefix(data, intact)
    assert changed > 150 * SCALE


def test_load_notes_say_what_a_recording_lacks(tmp_path):
    from pathlib import Path

    from colony.learning.dataset import load_notes

    header, chunks, _ = split(recording(tmp_path / "a.cds").read_bytes())
    (tmp_path / "b.cds").write_bytes(join(header, [chunks[k] for k in (0, 2)]))
    reordered = load_dataset(tmp_path / "b.cds")
    assert load_notes("b.cds", reordered.metadata, len(reordered)) == [
        f"warning: b.cds is incomplete ({reordered.metadata['incomplete']}); using the 5 rows it holds in order"]
    assert load_notes("a.cds", load_dataset(tmp_path / "a.cds").metadata, 30) == []
    old = load_dataset(Path(__file__).parent / "golden" / "v2.cds")
    assert load_notes("v2.cds", old.metadata, 6) == [
        "note: v2.cds is in format version 2, whose chunks carry no order check; record it again to have one"]
    assert load_notes("torn.cds", {"complete": False, "order_checked": True}, 4) == [
        "warning: torn.cds is incomplete (its recording did not end cleanly); using the 4 rows it holds in order"]


def test_export_of_an_old_recording_says_it_has_no_order_check(tmp_path, capsys):
    from pathlib import Path

    pytest.importorskip("pyarrow")
    golden = Path(__file__).parent / "golden" / "v2.cds"
    assert cli.main(["export", str(golden), "--to", "csv", "--out", str(tmp_path / "v2.csv")]) == 0
    assert f"colony export: note: {golden} is in format version 2, whose chunks carry no order check" \
        in capsys.readouterr().err


def test_write_dataset_keeps_every_column_and_the_invalid_rows(tmp_path):
    from colony.learning.dataset import write_dataset
    from colony.learning.dataset_rows import Dataset

    rng = np.random.default_rng(3)
    source = Dataset(observations=rng.uniform(0, 5, (6, 7)).astype(np.float32),
                     actions=rng.uniform(-2, 2, (6, 2)).astype(np.float32), robot=np.arange(6), step=np.zeros(6, int),
                     valid=np.array([True, False] * 3), metadata=dict(META), rewards=np.arange(6.0))
    back = load_dataset(write_dataset(tmp_path / "w.cds", source))
    for name in ("observations", "actions", "robot", "step", "valid", "rewards"):
        np.testing.assert_array_equal(getattr(back, name), getattr(source, name))
    assert back.columns == ("reward",)
