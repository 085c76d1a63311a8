"""Damaged and hostile weights files: every one is refused with ControllerFileError, cheaply."""

from __future__ import annotations

import re
import struct
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from colony.control import weights_file
from colony.control.mlp import MLPController
from colony.errors import ControllerFileError


def saved(path: Path, **weights) -> Path:
    net = MLPController(weights.get("hidden", np.full((8, 3), 0.5)), weights.get("output", np.full((4, 2), -0.5)))
    net.save(path)
    return path


def npy_header(shape, descr="<f8") -> bytes:
    """A version-1.0 .npy header declaring ``shape`` and ``descr``, as numpy writes it."""
    text = repr({"descr": descr, "fortran_order": False, "shape": tuple(shape)}).encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    text += b" " * pad + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text


def rewritten(source: Path, target: Path, replace: dict[str, bytes], compression=zipfile.ZIP_STORED) -> Path:
    """``source`` with the named members' bytes replaced (or added)."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w", compression) as new:
        for name in old.namelist():
            if name not in replace:
                new.writestr(name, old.read(name))
        for name, data in replace.items():
            new.writestr(name, data)
    return target


def test_an_encrypted_flag_is_refused(tmp_path):
    path = saved(tmp_path / "w.npz")
    raw = bytearray(path.read_bytes())
    central = raw.index(b"PK\x01\x02")
    raw[central + 8] |= 0x01  # one flipped bit: "encrypted" in the central directory
    path.write_bytes(bytes(raw))
    with pytest.raises(ControllerFileError, match="w.npz.*encrypted"):
        MLPController.load(path)


@pytest.mark.parametrize("name", ["bias.npy", "bias"])
def test_a_member_that_is_not_an_npy_array_is_refused(tmp_path, name):
    good = saved(tmp_path / "good.npz")
    with zipfile.ZipFile(good) as old, zipfile.ZipFile(tmp_path / "w.npz", "w") as new:
        for member in old.namelist():
            if member != "bias.npy":
                new.writestr(member, old.read(member))
        new.writestr(name, b"plain text, not an array")
    with pytest.raises(ControllerFileError, match="w.npz.*bias"):
        MLPController.load(tmp_path / "w.npz")


def test_a_damaged_lzma_member_is_refused(tmp_path):
    good = saved(tmp_path / "good.npz")
    path = rewritten(good, tmp_path / "w.npz", {}, compression=zipfile.ZIP_LZMA)
    raw = bytearray(path.read_bytes())
    start = raw.index(b"hidden_weights.npy") + len("hidden_weights.npy")
    raw[start + 20 : start + 40] = bytes(20)
    path.write_bytes(bytes(raw))
    with pytest.raises(ControllerFileError, match="w.npz"):
        MLPController.load(path)


@pytest.mark.parametrize("name", ["junk.npy", "hidden_weights.npy"])
def test_a_header_declaring_a_huge_shape_is_refused_before_reading(tmp_path, name):
    path = rewritten(saved(tmp_path / "good.npz"), tmp_path / "w.npz", {name: npy_header((10**6, 10**6))})
    with pytest.raises(ControllerFileError, match=r"w.npz.*(unknown key.*junk|declare 7.3 TiB \(hidden_weights alone float64 \(1000000, 1000000\)\))"):
        MLPController.load(path)


@pytest.mark.parametrize("name", ["junk.npy", "output_weights.npy"])
def test_a_compressed_bomb_is_refused_without_inflating_it(tmp_path, name):
    good = saved(tmp_path / "good.npz")
    path = tmp_path / "bomb.npz"
    shape = (4, 2) if name == "output_weights.npy" else (100_000_000 // 8,)
    with zipfile.ZipFile(good) as old, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as new:
        for member in old.namelist():
            if member != name:
                new.writestr(member, old.read(member))
        with new.open(name, "w", force_zip64=True) as member:
            member.write(npy_header(shape))
            zeros = bytes(1 << 20)
            for _ in range(100):  # 100 MB of zeros, about 100 kB deflated
                member.write(zeros)
    tracemalloc.start()
    try:
        with pytest.raises(ControllerFileError, match="bomb.npz.*(unknown key|output_weights)"):
            MLPController.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20, f"{peak / 2**20:.0f} MiB allocated to refuse the file"


@pytest.mark.parametrize("value", [1e300, -2e6])
def test_absurd_weights_are_refused(tmp_path, value):
    good = saved(tmp_path / "good.npz")
    with np.load(good) as npz:
        arrays = {key: npz[key] for key in npz.files}
    arrays["output_weights"] = np.full((4, 2), value)
    with open(tmp_path / "w.npz", "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(ControllerFileError, match=rf"output_weights.*{re.escape(f'{weights_file.MAX_ABS_VALUE:g}')}"):
        MLPController.load(tmp_path / "w.npz")
    with pytest.raises(ControllerFileError, match="output_weights"):
        MLPController(np.zeros((8, 3)), np.full((4, 2), value)).save(tmp_path / "never.npz")
    assert not (tmp_path / "never.npz").exists()


@pytest.mark.parametrize("key", ["input_scale", "output_scale"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_a_scale_that_is_not_positive_is_refused(tmp_path, key, value):
    good = saved(tmp_path / "good.npz")
    with np.load(good) as npz:
        arrays = {k: npz[k] for k in npz.files}
    assert key in arrays
    scale = np.ones_like(arrays[key])
    scale[0] = value
    arrays[key] = scale
    with open(tmp_path / "w.npz", "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(ControllerFileError, match=rf"{key} must be > 0"):
        MLPController.load(tmp_path / "w.npz")


def test_a_recording_given_as_weights_is_named_as_one(tmp_path):
    from colony.learning.dataset import DatasetWriter

    with DatasetWriter(tmp_path / "run.cds", {"source": "sim", "num_sensors": 7, "num_actions": 2}):
        pass
    with pytest.raises(ControllerFileError, match="run.cds is a recording") as info:
        MLPController.load(tmp_path / "run.cds")
    assert "allow_pickle" not in str(info.value)


def test_every_single_byte_flip_is_refused_or_loads_the_same_network(tmp_path):
    good = saved(tmp_path / "good.npz")
    expected = MLPController.load(good).to_chromosome()
    raw = good.read_bytes()
    rng = np.random.default_rng(0)
    damaged = tmp_path / "flip.npz"
    for position in rng.choice(len(raw), size=300, replace=False):
        flipped = bytearray(raw)
        flipped[position] ^= 1 << int(rng.integers(8))
        damaged.write_bytes(bytes(flipped))
        try:
            net = MLPController.load(damaged)
        except ControllerFileError:
            continue
        # zip metadata nobody checks (times, extra fields) may change; the weights may not silently
        np.testing.assert_array_equal(net.to_chromosome(), expected)


def zero_network(path: Path, hidden: int, compression) -> Path:
    """A 7-``hidden``-2 network of zeros written member by member (nothing of its size is held in memory)."""
    shapes = {"hidden_weights": (7, hidden), "output_weights": (hidden, 2)}
    small = {"format": np.array("colony.mlp"), "version": np.array(1), "layer_sizes": np.array([7, hidden, 2]),
             "bias": np.array(False), "input_scale": np.full(7, 0.2), "output_scale": np.full(2, 2.0)}
    with zipfile.ZipFile(path, "w", compression) as archive:
        for key, value in small.items():
            with archive.open(f"{key}.npy", "w") as member:
                np.lib.format.write_array(member, value)
        for key, shape in shapes.items():
            with archive.open(f"{key}.npy", "w", force_zip64=True) as member:
                member.write(npy_header(shape))
                for _ in range(shape[0] * shape[1] * 8 // 2**20):
                    member.write(bytes(2**20))
                member.write(bytes(shape[0] * shape[1] * 8 % 2**20))
    return path


def test_a_deflated_network_of_zeros_a_thousand_times_its_file_is_refused_unread(tmp_path):
    """The weights bomb, scaled down: a 7-200000-2 network of zeros, 15 kB deflated, 14 MB inflated."""
    bomb = zero_network(tmp_path / "bomb.npz", 200_000, zipfile.ZIP_DEFLATED)
    assert bomb.stat().st_size < 20_000
    tracemalloc.start()
    try:
        with pytest.raises(ControllerFileError, match=r"bomb.npz: its arrays declare 13.7 MiB .*more than 64 times "
                                                      r"the file's .* compression bomb"):
            MLPController.load(bomb)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2 * 2**20, f"{peak / 2**20:.1f} MiB allocated to refuse the file"
    stored = zero_network(tmp_path / "stored.npz", 200_000, zipfile.ZIP_STORED)  # the same network, not deflated
    assert MLPController.load(stored).n_hidden == 200_000


def test_mutated_weights_files_are_refused_or_load_the_same_network(tmp_path):
    """Seeded mutations of a saved network (stored and deflated): ControllerFileError, or the network unchanged."""
    from mutation import Mutator, fuzz_files

    net = MLPController(np.linspace(-1, 1, 24).reshape(8, 3), np.linspace(-0.5, 0.5, 8).reshape(4, 2))
    net.save(tmp_path / "net.npz")
    tokens = (npy_header((10**9, 6, 102)), npy_header((7, 3), "|O"), b"PK\x03\x04", b"PK\x01\x02", b"\xff" * 8,
              b"\x00" * 8, b"'shape': (", b"<f8", b"|b1", b"True")

    def check(loaded, data):
        np.testing.assert_array_equal(loaded.to_chromosome(), net.to_chromosome())

    for compression in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        good = rewritten(tmp_path / "net.npz", tmp_path / f"good{compression}.npz", {}, compression)
        outcome = fuzz_files(MLPController.load, good.read_bytes(), tmp_path, ".npz", count=1000,
                             mutator=Mutator(compression, tokens), allowed=ControllerFileError, check=check)
        print(f"weights ({'deflated' if compression else 'stored'}): {outcome}")
        assert outcome.escapes == [], outcome.escapes[:5]
        assert outcome.refused > 900
