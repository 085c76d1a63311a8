"""A compiled function's disk cache is stamped with every kernel module's source, so an edit to a
kernel it calls from another module recompiles it instead of running stale machine code."""

import importlib
import os
import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

from numba.core.registry import CPUDispatcher

import colony
from colony import kernel_cache

_CALLER = textwrap.dedent("""
    import numba
    from pkgx.physics import gain

    @numba.njit(cache=True)
    def run(x):
        return gain(x)
""")
_PHYSICS = "import numba\n\n@numba.njit(cache=True)\ndef gain(x):\n    return x * {}\n"
_MAIN = textwrap.dedent("""
    import sys
    from pathlib import Path
    from colony import kernel_cache
    if sys.argv[1] == "stamped":
        kernel_cache.install(Path(sys.argv[2]) / "pkgx", ["pkgx.physics", "pkgx.caller"], "pkgx")
    from pkgx.caller import run
    print(run(1.0))
""")


def _run(tmp_path: Path, mode: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=os.pathsep.join(
        [str(tmp_path), str(Path(colony.__file__).parent.parent)]))
    out = subprocess.run([sys.executable, str(tmp_path / "main.py"), mode, str(tmp_path)], env=env,
                         capture_output=True, text=True, timeout=300, check=True)
    return float(out.stdout.split()[-1])


def _package(tmp_path: Path, factor: int) -> None:
    pkg = tmp_path / "pkgx"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(_CALLER)
    (pkg / "physics.py").write_text(_PHYSICS.format(factor))
    (tmp_path / "main.py").write_text(_MAIN)


def _edit_physics(tmp_path: Path, factor: int) -> None:
    path = tmp_path / "pkgx" / "physics.py"
    stat = path.stat()
    path.write_text(_PHYSICS.format(factor))
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))


def test_an_edit_to_a_called_kernel_recompiles_its_caller(tmp_path):
    _package(tmp_path, 2)
    assert _run(tmp_path, "stamped") == 2.0
    _edit_physics(tmp_path, 3)
    assert _run(tmp_path, "stamped") == 3.0


def test_without_the_stamp_numba_runs_the_callers_stale_code(tmp_path):
    # The hazard the stamp removes: numba alone checks only the caller's own file.
    _package(tmp_path, 2)
    assert _run(tmp_path, "plain") == 2.0
    _edit_physics(tmp_path, 3)
    assert _run(tmp_path, "plain") == 2.0


def test_every_module_with_a_cached_kernel_is_in_the_stamp():
    modules = set()
    for info in pkgutil.walk_packages(colony.__path__, "colony."):
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and type(value._cache).__name__ != "NullCache":
                modules.add(value.py_func.__module__)
    assert modules == set(kernel_cache.KERNEL_MODULES)


def test_colony_kernels_carry_the_digest_of_every_kernel_module():
    from colony.learning import population_loops

    root = Path(colony.__file__).parent
    paths = [root.joinpath(*name.split(".")[1:]).with_suffix(".py") for name in kernel_cache.KERNEL_MODULES]
    dispatcher = next(v for v in vars(population_loops).values() if isinstance(v, CPUDispatcher))
    stamp = dispatcher._cache._impl.locator.get_source_stamp()
    assert stamp[1] == kernel_cache.sources_digest(paths)


def test_the_digest_changes_with_any_one_file(tmp_path):
    paths = [tmp_path / f"m{i}.py" for i in range(3)]
    for i, path in enumerate(paths):
        path.write_text(f"x = {i}\n")
    before = kernel_cache.sources_digest(paths)
    for path in paths:
        text = path.read_text()
        path.write_text(text + "# edited\n")
        assert kernel_cache.sources_digest(paths) != before
        path.write_text(text)
    assert kernel_cache.sources_digest(paths) == before


def test_a_missing_module_counts_as_empty_so_an_install_without_sources_still_imports(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "gone.py").write_text("")
    assert kernel_cache.sources_digest([tmp_path / "gone.py"]) == kernel_cache.sources_digest([empty / "gone.py"])


def test_a_package_reached_through_a_symlink_is_stamped(tmp_path):
    # A venv or checkout under a symlinked directory: Python names the kernels' files by the link.
    real = tmp_path / "real"
    real.mkdir()
    _package(real, 2)
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=os.pathsep.join(
        [str(link), str(Path(colony.__file__).parent.parent)]))

    def run() -> float:
        out = subprocess.run([sys.executable, "-c", _MAIN, "stamped", str(link)], env=env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=300, check=True)
        return float(out.stdout.split()[-1])

    assert run() == 2.0
    _edit_physics(link, 3)
    assert run() == 3.0
