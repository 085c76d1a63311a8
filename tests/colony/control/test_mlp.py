"""MLPController: forward pass, chromosome layout, and the .npz file format."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from colony.errors import ConfigError, ControllerFileError
from colony.control.mlp import DEFAULT_MAX_RANGE, DEFAULT_MAX_WHEEL_SPEED, MLPController


def _sigmoid(u: float) -> float:
    return 1.0 / (1.0 + np.exp(-u))


def test_forward_matches_hand_computed_network():
    # 2 inputs, 2 hidden, 1 output, with biases; every number chosen by hand.
    wh = [[1.0, -2.0], [0.5, 0.25], [0.1, -0.3]]  # rows: input 0, input 1, bias
    wo = [[2.0], [-1.0], [0.5]]  # rows: hidden 0, hidden 1, bias
    net = MLPController(wh, wo, input_scale=[0.5, 0.25], output_scale=3.0)
    obs = np.array([[2.0, 4.0]], dtype=np.float32)  # scaled: [1.0, 1.0]
    h0 = _sigmoid(1.0 * 1.0 + 0.5 * 1.0 + 0.1)
    h1 = _sigmoid(-2.0 * 1.0 + 0.25 * 1.0 - 0.3)
    expected = 3.0 * (2.0 * h0 - 1.0 * h1 + 0.5)
    out = net.act(obs)
    assert out.dtype == np.float32 and out.shape == (1, 1)
    assert out[0, 0] == pytest.approx(expected, rel=1e-6)


def test_no_bias_is_the_papers_equation_3():
    wh = [[1.0, -2.0], [0.5, 0.25]]
    wo = [[2.0], [-1.0]]
    net = MLPController(wh, wo, bias=False, input_scale=1.0, output_scale=1.0)
    x = np.array([[0.3, -0.7]])
    u = x @ np.array(wh)
    expected = (1 / (1 + np.exp(-u))) @ np.array(wo)
    np.testing.assert_allclose(net.act(x), expected, rtol=1e-6)
    assert net.n_weights == 6


def test_act_batches_any_n_including_zero():
    net = MLPController.from_chromosome(np.linspace(-1, 1, MLPController.chromosome_length(7, 4, 2)), n_hidden=4)
    assert net.act(np.zeros((0, 7))).shape == (0, 2)
    obs = np.random.default_rng(0).uniform(0, DEFAULT_MAX_RANGE, (13, 7)).astype(np.float32)
    batch = net.act(obs)
    rows = np.vstack([net.act(obs[i : i + 1]) for i in range(13)])
    np.testing.assert_array_equal(batch, rows)


def test_default_scaling_maps_ranges_to_unit_interval():
    net = MLPController(np.zeros((8, 3)), np.zeros((4, 2)))
    np.testing.assert_allclose(net.input_scale, 1 / DEFAULT_MAX_RANGE)
    np.testing.assert_allclose(net.output_scale, DEFAULT_MAX_WHEEL_SPEED)


@pytest.mark.parametrize("shape", [(7,), (3, 6), (2, 7, 1)])
def test_act_refuses_wrong_observation_shape(shape):
    net = MLPController(np.zeros((8, 3)), np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="observations must have shape"):
        net.act(np.zeros(shape))


def test_constructor_refuses_inconsistent_or_bad_weights():
    with pytest.raises(ConfigError, match="output_weights must have 4 rows"):
        MLPController(np.zeros((8, 3)), np.zeros((3, 2)))
    with pytest.raises(ConfigError, match="finite"):
        MLPController(np.full((8, 3), np.nan), np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="input_scale"):
        MLPController(np.zeros((8, 3)), np.zeros((4, 2)), input_scale=[1.0, 2.0])
    with pytest.raises(ConfigError, match="output_scale must be finite and > 0"):
        MLPController(np.zeros((8, 3)), np.zeros((4, 2)), output_scale=0.0)


def test_chromosome_layout_is_equation_4():
    n_in, n_hid, n_out = 3, 2, 2
    c = np.arange(MLPController.chromosome_length(n_in, n_hid, n_out, bias=False), dtype=float)
    net = MLPController.from_chromosome(c, n_inputs=n_in, n_hidden=n_hid, n_outputs=n_out, bias=False)
    # wh_11, wh_12, wh_21, ... then wo_11, wo_12, wo_21, wo_22.
    assert net.hidden_weights[0, 1] == 1.0 and net.hidden_weights[1, 0] == 2.0
    assert net.output_weights[0, 0] == 6.0 and net.output_weights[1, 1] == 9.0
    np.testing.assert_array_equal(net.to_chromosome(), c)


@settings(max_examples=30, deadline=None)
@given(
    n_in=st.integers(1, 8),
    n_hid=st.integers(1, 12),
    n_out=st.integers(1, 3),
    bias=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_chromosome_round_trip(n_in, n_hid, n_out, bias, seed):
    c = np.random.default_rng(seed).normal(size=MLPController.chromosome_length(n_in, n_hid, n_out, bias))
    net = MLPController.from_chromosome(c, n_inputs=n_in, n_hidden=n_hid, n_outputs=n_out, bias=bias)
    np.testing.assert_array_equal(net.to_chromosome(), c)
    assert (net.n_inputs, net.n_hidden, net.n_outputs, net.bias, net.n_weights) == (n_in, n_hid, n_out, bias, c.size)


def test_from_chromosome_refuses_wrong_length():
    with pytest.raises(ConfigError, match=r"needs shape \(102,\)"):
        MLPController.from_chromosome(np.zeros(101))


def test_save_load_round_trip(tmp_path: Path):
    rng = np.random.default_rng(3)
    c = rng.normal(size=MLPController.chromosome_length(7, 5, 2))
    net = MLPController.from_chromosome(c, n_hidden=5, input_scale=rng.uniform(0.1, 1, 7), output_scale=[1.5, 2.5])
    path = tmp_path / "weights.bin"  # saved exactly at the given path, whatever its suffix
    net.save(path)
    back = MLPController.load(path)
    np.testing.assert_array_equal(back.to_chromosome(), c)
    np.testing.assert_array_equal(back.input_scale, net.input_scale)
    np.testing.assert_array_equal(back.output_scale, net.output_scale)
    assert back.bias and back.n_hidden == 5
    obs = rng.uniform(0, 5, (9, 7))
    np.testing.assert_array_equal(back.act(obs), net.act(obs))


def test_save_load_without_bias(tmp_path: Path):
    net = MLPController(np.ones((7, 3)), np.ones((3, 2)), bias=False)
    net.save(tmp_path / "w.npz")
    assert not MLPController.load(tmp_path / "w.npz").bias


# ------------------------------------------------------------------- malformed files


def _good_arrays() -> dict[str, np.ndarray]:
    return {
        "format": np.array("colony.mlp"),
        "version": np.array(1, dtype=np.int64),
        "layer_sizes": np.array([7, 3, 2], dtype=np.int64),
        "bias": np.array(True),
        "hidden_weights": np.zeros((8, 3)),
        "output_weights": np.zeros((4, 2)),
        "input_scale": np.full(7, 0.2),
        "output_scale": np.full(2, 2.0),
    }


def _write(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def test_good_arrays_load(tmp_path: Path):
    assert MLPController.load(_write(tmp_path / "ok.npz", _good_arrays())).n_hidden == 3


@pytest.mark.parametrize("key", sorted(_good_arrays()))
def test_missing_key_refused(tmp_path: Path, key: str):
    arrays = _good_arrays()
    del arrays[key]
    path = _write(tmp_path / "w.npz", arrays)
    with pytest.raises(ControllerFileError, match=rf"w\.npz.*missing key.*{key}"):
        MLPController.load(path)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("hidden_weights", np.zeros((7, 3)), "hidden_weights must have shape"),
        ("output_weights", np.zeros((4, 3)), "output_weights must have shape"),
        ("input_scale", np.full(6, 0.2), "input_scale must have shape"),
        ("layer_sizes", np.array([7, 3]), "layer_sizes"),
        ("layer_sizes", np.array([7.0, 3.0, 2.0]), "layer_sizes"),
        ("hidden_weights", np.full((8, 3), np.nan), "NaN"),
        ("output_weights", np.full((4, 2), np.inf), "NaN or infinite"),
        ("output_scale", np.array([2.0, -1.0]), "output_scale must be > 0"),
        ("hidden_weights", np.zeros((8, 3), dtype=np.int64), "must be a float array"),
        ("version", np.array(2), "unsupported format version 2"),
        ("version", np.array("1"), "version must be a scalar"),
        ("format", np.array("something.else"), "format must be"),
        ("bias", np.array([True, False]), "bias must be a scalar"),
    ],
)
def test_malformed_value_refused(tmp_path: Path, key: str, value: np.ndarray, message: str):
    arrays = _good_arrays()
    arrays[key] = value
    path = _write(tmp_path / "bad.npz", arrays)
    with pytest.raises(ControllerFileError, match=message) as info:
        MLPController.load(path)
    assert "bad.npz" in str(info.value)


def test_pickled_object_array_refused(tmp_path: Path):
    arrays = _good_arrays()
    arrays["hidden_weights"] = np.array([object()] * 3, dtype=object)
    path = tmp_path / "pickled.npz"
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)  # np.savez pickles object arrays
    with pytest.raises(ControllerFileError, match="pickled.npz"):
        MLPController.load(path)


def test_unknown_key_refused(tmp_path: Path):
    arrays = _good_arrays()
    arrays["extra"] = np.zeros(1)
    with pytest.raises(ControllerFileError, match="unknown key"):
        MLPController.load(_write(tmp_path / "w.npz", arrays))


def test_non_npz_files_refused(tmp_path: Path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(ControllerFileError, match="garbage.npz"):
        MLPController.load(garbage)
    pickled = tmp_path / "pickle.npz"
    pickled.write_bytes(pickle.dumps({"hidden_weights": [1, 2]}))
    with pytest.raises(ControllerFileError, match="pickle.npz"):
        MLPController.load(pickled)
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(ControllerFileError, match="not an .npz archive"):
        MLPController.load(single)
    with pytest.raises(ControllerFileError, match="absent.npz: controller file does not exist"):
        MLPController.load(tmp_path / "absent.npz")


def test_a_damaged_compressed_file_is_refused(tmp_path: Path):
    path = tmp_path / "compressed.npz"
    net = MLPController(np.ones((8, 3)), np.ones((4, 2)))
    net.save(tmp_path / "plain.npz")
    with np.load(tmp_path / "plain.npz") as npz:
        np.savez_compressed(path, **{key: npz[key] for key in npz.files})
    MLPController.load(path)  # intact, it loads
    raw = bytearray(path.read_bytes())
    raw[200:260] = bytes(b ^ 0xFF for b in raw[200:260])
    path.write_bytes(bytes(raw))
    with pytest.raises(ControllerFileError, match="compressed.npz"):
        MLPController.load(path)


def test_save_to_an_unwritable_path_names_it(tmp_path: Path):
    net = MLPController(np.ones((8, 3)), np.ones((4, 2)))
    with pytest.raises(ControllerFileError, match="cannot write controller file .*missing"):
        net.save(tmp_path / "missing" / "w.npz")
    with pytest.raises(ControllerFileError, match="cannot write"):
        net.save(tmp_path)
