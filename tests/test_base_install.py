"""A base install (no extras) runs every command: its dependencies import, and python-can's udp_multicast works.

The cheap test runs always, in this environment, against the base dependencies pyproject.toml
names. The slow one (``COLONY_FRESH_VENV=1``) makes a fresh venv from a clean copy of the tree,
``pip install .`` without extras, and runs ``colony mock-robots --can`` and
``tools/collect_from_robots.py`` against it there.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_IMPORT_NAMES = {"python-can": "can", "pyserial": "serial", "pillow": "PIL", "tomli-w": "tomli_w", "tbb": None}
"""Import name of a distribution whose module is named otherwise; None: a native library, no module."""


def _base_dependencies() -> list[str]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = []
    for spec in project["dependencies"]:
        requirement, _, marker = spec.partition(";")
        if marker and "platform_machine" in marker and not any(
            machine in marker for machine in (os.uname().machine,)
        ):
            continue
        names.append(re.split(r"[<>=!~ \[]", requirement.strip(), maxsplit=1)[0])
    return names


def test_every_base_dependency_imports_and_msgpack_is_one():
    names = _base_dependencies()
    assert "msgpack" in names  # python-can's udp_multicast needs it; python-can does not pull it in
    for name in names:
        importlib.metadata.version(name)  # installed
        module = _IMPORT_NAMES.get(name, name)
        if module is not None:
            importlib.import_module(module)


def test_udp_multicast_constructs_its_bus_with_the_base_dependencies():
    import can

    try:
        bus = can.Bus(interface="udp_multicast", channel="239.74.163.2", port=43113 + os.getpid() % 1000, fd=False)
    except OSError as err:  # no multicast route in this sandbox: the import path was what mattered
        pytest.skip(f"no IPv4 multicast here: {err}")
    bus.shutdown()


@pytest.mark.skipif(not os.environ.get("COLONY_FRESH_VENV"), reason="slow (a fresh venv); set COLONY_FRESH_VENV=1")
def test_a_fresh_venv_runs_mock_robots_over_can_and_the_collection_tool(tmp_path):
    source = tmp_path / "src"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".git", "*.egg-info", "__pycache__", ".*cache", "build"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", str(source)], check=True, timeout=1800)
    robots = subprocess.Popen(
        [str(python), "-m", "colony.cli", "mock-robots", "--can", "--duration", "60", "--watchdog-s", "2"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        assert "robots" in robots.stdout.readline()
        result = subprocess.run(
            [str(python), str(source / "tools" / "collect_from_robots.py"), "--interface", "udp_multicast",
             "--channel", "239.74.163.2", "--watchdog-s", "2", "--duration", "3",
             "--out", str(tmp_path / "robots.cds")],
            cwd=tmp_path, capture_output=True, text=True, timeout=300,
        )
        assert result.returncode == 0, result.stdout + result.stderr
        assert (tmp_path / "robots.cds").exists()
    finally:
        robots.terminate()
        robots.wait(10)
