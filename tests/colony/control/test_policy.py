"""PolicyController: any dense stack in NumPy, saved and loaded without pickle, and named by --controller."""

import json
import zipfile

import numpy as np
import pytest

from colony.commands.arguments import load_controller
from colony.control.mlp import MLPController
from colony.control.policy import ACTIVATIONS, PolicyController
from colony.control.saved import load_saved
from colony.errors import ConfigError, ControllerFileError


def _policy(sizes=(7, 16, 8, 2), activations=None, seed=0, scale=1.0, limit=2.0):
    rng = np.random.default_rng(seed)
    layers = [(rng.normal(0, scale, (b, a)), rng.normal(0, scale, b)) for a, b in zip(sizes[:-1], sizes[1:])]
    return PolicyController(layers, limit, activations)


def test_act_is_the_dense_stack_by_hand():
    w0, b0 = np.array([[1.0, -1.0], [0.5, 0.0], [0.0, 2.0]]), np.array([0.0, -1.0, 0.5])
    w1, b1 = np.array([[1.0, 1.0, 1.0], [-1.0, 0.0, 1.0]]), np.array([0.1, 0.0])
    policy = PolicyController([(w0, b0), (w1, b1)], 1.5, ["relu", "identity"])
    x = np.array([[2.0, 1.0], [0.0, 3.0]], np.float32)
    hidden = np.maximum(x @ w0.T + b0, 0)
    expected = np.clip(hidden @ w1.T + b1, -1.5, 1.5)
    np.testing.assert_allclose(policy.act(x), expected, rtol=1e-6)
    assert policy.act(x).dtype == np.float32
    assert np.abs(policy.act(x)).max() == np.float32(1.5)  # a row was clipped


def test_the_default_activations_are_tanh_then_a_linear_mean():
    policy = _policy()
    assert policy.activations == ["tanh", "tanh", "identity"]
    x = np.random.default_rng(1).uniform(0, 5, (9, 7)).astype(np.float32)
    (w0, b0), (w1, b1), (w2, b2) = policy.layers
    expected = np.clip(np.tanh(np.tanh(x @ w0.T + b0) @ w1.T + b1) @ w2.T + b2, -2, 2)
    np.testing.assert_allclose(policy.act(x), expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("activation", sorted(ACTIVATIONS))
def test_every_activation_matches_pytorch(activation):
    torch = pytest.importorskip("torch")
    modules = {"identity": torch.nn.Identity(), "tanh": torch.nn.Tanh(), "relu": torch.nn.ReLU(),
               "leaky_relu": torch.nn.LeakyReLU(), "elu": torch.nn.ELU(), "sigmoid": torch.nn.Sigmoid(),
               "silu": torch.nn.SiLU()}
    x = np.linspace(-6, 6, 101, dtype=np.float32)
    np.testing.assert_allclose(ACTIVATIONS[activation](x), modules[activation](torch.from_numpy(x)).numpy(),
                               rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("sizes", [(7, 2), (7, 64, 64, 2), (7, 5, 9, 3, 2)])
def test_save_and_load_keep_every_layer_and_activation(sizes, tmp_path):
    names = sorted(ACTIVATIONS)
    activations = [names[k % len(names)] for k in range(len(sizes) - 1)]
    policy = _policy(sizes, activations, seed=len(sizes), scale=3.0, limit=1.7)
    path = tmp_path / "policy.npz"
    policy.save(path)
    loaded = PolicyController.load(path)
    assert loaded.activations == activations and loaded.limit == 1.7
    for (w, b), (w2, b2) in zip(policy.layers, loaded.layers, strict=True):
        np.testing.assert_array_equal(w, w2)
        np.testing.assert_array_equal(b, b2)
    x = np.random.default_rng(2).uniform(0, 5, (20, 7)).astype(np.float32)
    np.testing.assert_array_equal(loaded.act(x), policy.act(x))
    assert isinstance(load_saved(path), PolicyController)
    assert isinstance(load_controller(str(path)), PolicyController)
    with zipfile.ZipFile(path) as archive:  # numbers only: nothing a loader would unpickle
        assert all(not np.load(archive.open(n), allow_pickle=False).dtype.hasobject for n in archive.namelist())


def test_load_saved_tells_the_networks_file_from_the_policys(tmp_path):
    rng = np.random.default_rng(0)
    net = MLPController(rng.normal(size=(8, 10)), rng.normal(size=(11, 2)))
    net.save(tmp_path / "net.npz")
    assert isinstance(load_saved(tmp_path / "net.npz"), MLPController)
    assert isinstance(load_controller(str(tmp_path / "net.npz")), MLPController)


def _rewrite(path, out, **changes):
    with np.load(path, allow_pickle=False) as data:
        members = {k: data[k] for k in data.files}
    members.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del members[key]
    with open(out, "wb") as fh:
        np.savez(fh, **members)
    return out


@pytest.mark.parametrize(
    ("changes", "phrase"),
    [
        ({"version": np.array(2)}, "unsupported format version 2"),
        ({"architecture": np.frombuffer(b"{not json", np.uint8)}, "architecture is not the JSON"),
        ({"architecture": np.frombuffer(json.dumps({"activations": ["tanh", "swish"], "limit": 2}).encode(),
                                        np.uint8)}, "unknown activation(s) ['swish']"),
        ({"architecture": np.frombuffer(json.dumps({"activations": ["tanh"], "limit": 2}).encode(), np.uint8)},
         "do not match the 1 layers"),
        ({"weight_1": None}, "do not match the 2 layers"),
        ({"weight_1": np.zeros((2, 5))}, "with in = 4"),
        ({"bias_1": np.array([np.nan, 0.0])}, "not finite"),
        ({"weight_0": np.zeros((4, 7), dtype=object)}, "pickled"),
        ({"limit": np.array(2.0)}, "unknown key(s) ['limit']"),
    ],
)
def test_a_damaged_policy_file_is_refused_naming_the_problem(changes, phrase, tmp_path):
    path = tmp_path / "policy.npz"
    _policy((7, 4, 2)).save(path)
    bad = _rewrite(path, tmp_path / "bad.npz", **changes)
    with pytest.raises(ControllerFileError, match="bad.npz") as caught:
        load_saved(bad)
    assert phrase in str(caught.value)


@pytest.mark.parametrize(
    ("layers", "activations", "phrase"),
    [
        ([], None, "1 to 32 layers"),
        ([(np.zeros((3, 7)), np.zeros(3))], None, "must give 2 wheel speeds"),
        ([(np.zeros((3, 7)), np.zeros(3)), (np.zeros((2, 4)), np.zeros(2))], None, "with in = 3"),
        ([(np.zeros((2, 7)), np.zeros(3))], None, "(out, in) and (out,)"),
        ([(np.zeros((2, 7)), np.zeros(2))], ["tanh", "tanh"], "1 layers but 2 activations"),
        ([(np.full((2, 7), np.inf), np.zeros(2))], None, "not finite"),
    ],
)
def test_a_bad_policy_is_refused_at_construction(layers, activations, phrase):
    with pytest.raises(ConfigError) as caught:
        PolicyController(layers, 2.0, activations)
    assert phrase in str(caught.value)


def test_act_refuses_readings_of_another_width():
    with pytest.raises(ConfigError, match=r"\(N, 7\)"):
        _policy().act(np.zeros((3, 5), np.float32))


def test_save_into_a_folder_is_refused(tmp_path):
    with pytest.raises(ControllerFileError, match="folder"):
        _policy().save(tmp_path)
