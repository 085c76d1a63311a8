"""The layer order of the packages, held by import-linter's contracts in pyproject.toml."""

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sysconfig.get_path("scripts")) / "lint-imports"


def lint(root: Path) -> subprocess.CompletedProcess:
    """lint-imports run on the packages under ``root`` with the project's contracts."""
    return subprocess.run([str(LINT), "--config", str(ROOT / "pyproject.toml"), "--no-cache"], cwd=root,
                          env={"PYTHONPATH": str(root), "PATH": str(LINT.parent)}, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    """The two packages copied aside (without their numba caches), to break on purpose."""
    root = tmp_path_factory.mktemp("tree")
    for package in ("colony", "firmware_protocol"):
        shutil.copytree(ROOT / package, root / package, ignore=shutil.ignore_patterns("__pycache__"))
    return root


def test_every_import_points_down_the_layers():
    run = lint(ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "Contracts: 3 kept, 0 broken." in run.stdout


@pytest.mark.parametrize(("module", "line", "contract"), [
    ("colony/sim/world.py", "import colony.control.controllers", "colony's layers"),
    ("colony/control/rollout.py", "from colony.learning import dataset", "colony's layers"),
    ("colony/study/config.py", "import colony.commands.arguments", "colony's layers"),
    ("firmware_protocol/wire/crc.py", "import colony.errors", "firmware_protocol knows bytes"),
    ("colony/sim/world.py", "import colony.sim.swarm", "no import cycles"),
])
def test_an_upward_import_breaks_a_contract(copy, module, line, contract):
    path = copy / module
    original = path.read_text()
    path.write_text(original + f"\n{line}  # an upward import\n")
    try:
        run = lint(copy)
    finally:
        path.write_text(original)
    assert run.returncode != 0
    assert f"{contract}" in run.stdout and "BROKEN" in run.stdout, run.stdout
