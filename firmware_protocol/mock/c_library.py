"""Builds and loads the shared library that runs the C firmware (``c/colony_firmware.c``) in the mock.

The library is compiled from the package's C sources with the system C compiler (``cc``, or
``$CC``) the first time it is needed, into a cache folder keyed by a hash of the sources and
flags, so an edited source is rebuilt and concurrent processes share one build (each writes aside
and renames). ``COLONY_C_FIRMWARE_LIBRARY`` names a library to load instead (the tests point it at
one they built, also one with AddressSanitizer and UndefinedBehaviorSanitizer).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from firmware_protocol.errors import FirmwareBuildError

__all__ = ["C_DIR", "SOURCES", "WARNINGS", "SANITIZERS", "LIBRARY_ENV", "build_library", "library_path", "load_library"]

C_DIR = Path(__file__).resolve().parents[1] / "c"
"""The C sources: the generated codec, the MAC, the firmware and the mock's hardware layer."""
SOURCES = ("colony_protocol.c", "colony_auth.c", "colony_firmware.c", "colony_mock_hal.c")
WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion", "-Wshadow")
SANITIZERS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g")
LIBRARY_ENV = "COLONY_C_FIRMWARE_LIBRARY"
_CACHE_ENV = "COLONY_C_FIRMWARE_CACHE"
_BUILD_TIMEOUT_S = 120.0


def _compiler() -> str:
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not compiler:
        raise FirmwareBuildError(
            "the C firmware needs a C compiler (cc, gcc or clang on PATH, or $CC): install one "
            "(Debian: apt-get install gcc) or run the mock with the Python firmware"
        )
    return compiler


def _flags(sanitize: bool) -> list[str]:
    return [*WARNINGS, "-fPIC", "-shared", *(("-O1", *SANITIZERS) if sanitize else ("-O2",))]


def _cache_dir() -> Path:
    if os.environ.get(_CACHE_ENV):
        return Path(os.environ[_CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or (Path.home() / ".cache")
    return Path(base) / "colony" / "c-firmware"


def build_library(folder: Path | str, *, sanitize: bool = False) -> Path:
    """Compile the firmware, the codec and the mock's hardware layer into a shared library in ``folder``.

    An existing build of the same sources and flags is reused. Returns its path.

    Raises:
        FirmwareBuildError: no C compiler, or the sources do not compile (the compiler's output
            is in the message).
    """
    compiler = _compiler()
    flags = _flags(sanitize)
    digest = hashlib.sha256(" ".join([compiler, *flags]).encode())
    for name in (*SOURCES, "colony_protocol.h", "colony_auth.h", "colony_firmware.h"):
        digest.update((C_DIR / name).read_bytes())
    folder = Path(folder)
    target = folder / f"libcolony_firmware-{digest.hexdigest()[:16]}{'-sanitized' if sanitize else ''}.so"
    if target.is_file():
        return target
    folder.mkdir(parents=True, exist_ok=True)
    handle, partial = tempfile.mkstemp(prefix=target.name + ".", suffix=".part", dir=folder)
    os.close(handle)
    try:
        result = subprocess.run(
            [compiler, *flags, f"-I{C_DIR}", *(str(C_DIR / name) for name in SOURCES), "-o", partial],
            capture_output=True, text=True, check=False, timeout=_BUILD_TIMEOUT_S,
        )
        if result.returncode != 0:
            raise FirmwareBuildError(f"the C firmware did not compile ({compiler}):\n{result.stderr.strip()}")
        os.replace(partial, target)
    except subprocess.TimeoutExpired as err:
        raise FirmwareBuildError(f"building the C firmware took over {_BUILD_TIMEOUT_S:g} s") from err
    except OSError as err:
        raise FirmwareBuildError(f"cannot build the C firmware into {folder}: {err}") from err
    finally:
        Path(partial).unlink(missing_ok=True)
    return target


def library_path() -> Path:
    """The library to load: ``$COLONY_C_FIRMWARE_LIBRARY`` if set, else a cached build of the sources."""
    named = os.environ.get(LIBRARY_ENV)
    if named:
        path = Path(named)
        if not path.is_file():
            raise FirmwareBuildError(f"{LIBRARY_ENV}={named!r} names no file; unset it to build the C firmware")
        return path
    return build_library(_cache_dir())


_LOADED: dict[Path, ctypes.CDLL] = {}


def load_library(path: Path | None = None) -> ctypes.CDLL:
    """Load (once per process) the firmware library at ``path`` (default :func:`library_path`) and declare its functions."""
    path = (path or library_path()).resolve()
    library = _LOADED.get(path)
    if library is not None:
        return library
    try:
        library = ctypes.CDLL(str(path))
    except OSError as err:
        raise FirmwareBuildError(f"cannot load the C firmware library {path}: {err}") from err
    c = ctypes
    u8, u16, u32, p = c.c_uint8, c.c_uint16, c.c_uint32, c.c_void_p
    signatures = {
        "colony_mock_robot_size": (c.c_size_t, []),
        "colony_mock_robot_init": (c.c_int, [p, u8, c.c_int, u16, u16, u16, u16, u8, u16, u16, u16, u16, u32, c.c_char_p,
                                             u8, u32]),
        "colony_mock_robot_inputs": (None, [p, u32, p, u8, p, u8, u8]),
        "colony_mock_robot_set_random": (None, [p, u16]),
        "colony_mock_robot_hang": (None, [p, u32]),
        "colony_mock_robot_hold": (None, [p, u8]),
        "colony_mock_robot_can_rx": (None, [p, u16, c.c_char_p, u8, c.c_int]),
        "colony_mock_robot_serial_rx": (None, [p, c.c_char_p, c.c_size_t]),
        "colony_mock_robot_drain": (None, [p]),
        "colony_mock_robot_firmware": (p, [p]),
        "colony_mock_robot_take_outbox": (c.c_size_t, [p, p, c.c_size_t]),
        "colony_mock_robot_state": (None, [p, p]),
        "colony_fw_boot": (None, [p]),
        "colony_fw_poll": (None, [p]),
        "colony_fw_on_can": (None, [p, u16, c.c_char_p, u8, c.c_int]),
        "colony_fw_on_serial": (None, [p, c.c_char_p, c.c_size_t]),
        "colony_fw_note_overrun": (None, [p, u32]),
        "colony_auth_tag": (u32, [c.c_char_p, c.c_char_p, c.c_size_t]),
    }
    for name, (result, arguments) in signatures.items():
        function = getattr(library, name)
        function.restype = result
        function.argtypes = arguments
    _LOADED[path] = library
    return library
