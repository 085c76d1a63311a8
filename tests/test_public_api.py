"""Every public name the README and docs show resolves from the place they show it."""

import importlib

import pytest

DOCUMENTED = {
    "colony": [
        "parallel_env", "env", "Swarm", "make_world", "random_poses", "load_dataset", "hardware_env",
        "World", "Cell", "RobotSpec", "Dataset", "ColonyEnv", "WORLD_NAMES", "maze_world", "aggregate_world",
        "empty_world", "ColonyError", "ConfigError", "ActionError", "DatasetError", "ControllerFileError",
        "HardwareError", "MapFormatError", "WorldError", "vector_env", "sb3_vec_env", "maze_v0", "aggregate_v0",
        "empty_v0",
    ],
    "colony.rl": ["vector_env", "sb3_vec_env", "ColonyVectorEnv"],
    "colony.controllers": ["Controller", "RuleController", "RandomController", "MLPController", "PolicyController"],
    "colony.rollout": ["run_env", "run", "recording_metadata", "rule_speed_stats", "Trajectory"],
    "colony.cli": ["main", "load_controller", "integer_at_least", "positive_number"],
    "colony.hardware": ["Calibration", "HardwareEnv", "SimPhysics", "hardware_env"],
    "colony.errors": ["ColonyError"],
    "firmware_protocol.link": ["Link", "RobotStatus", "CycleResult"],
    "firmware_protocol.generate": ["main", "products", "stale"],
    "firmware_protocol.mock": ["MockColony", "FaultPlan", "MockRobotFirmware"],
    "firmware_protocol.transport": ["CanTransport", "SerialTransport", "Transport"],
}


@pytest.mark.parametrize("module", sorted(DOCUMENTED))
def test_documented_names_resolve(module):
    loaded = importlib.import_module(module)
    missing = [name for name in DOCUMENTED[module] if not hasattr(loaded, name)]
    assert missing == [], f"{module} lacks {missing}"


@pytest.mark.parametrize("package", ["colony", "firmware_protocol"])
def test_every_name_in_all_resolves(package):
    loaded = importlib.import_module(package)
    assert [name for name in loaded.__all__ if not hasattr(loaded, name)] == []


def test_the_re_export_paths_name_the_same_objects():
    from colony.control.controllers import RuleController
    from colony.control.rollout import run_env
    from firmware_protocol.host.link import Link

    assert importlib.import_module("colony.controllers").RuleController is RuleController
    assert importlib.import_module("colony.rollout").run_env is run_env
    assert importlib.import_module("firmware_protocol.link").Link is Link
    assert importlib.import_module("firmware_protocol").Link is Link


def test_both_packages_ship_the_typed_marker():
    from importlib.resources import files

    for package in ("colony", "firmware_protocol"):
        assert files(package).joinpath("py.typed").is_file()


def test_no_install_hint_names_the_package_index_s_other_colony():
    """``pip install 'colony[rl]'`` would install Colony Framework: hints say how to install this project."""
    import re
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    assert tomllib.loads((root / "pyproject.toml").read_text())["project"]["name"] == "colony-robots"
    texts = [*root.joinpath("colony").rglob("*.py"), *root.joinpath("tools").rglob("*.py"), root / "README.md",
             *root.joinpath("docs").glob("*.md")]
    wrong = [str(p) for p in texts if re.search(r"pip install '?colony(\[|'| |$)", p.read_text(), re.M)]
    assert wrong == []
