"""The package boundary: no simulation imports, an explicit and complete public API."""

import subprocess
import sys

import firmware_protocol


def test_importing_the_protocol_never_imports_the_simulator():
    modules = ("firmware_protocol", "firmware_protocol.generate", "firmware_protocol.mock", "firmware_protocol.link",
               "firmware_protocol.transport")
    code = (
        f"import sys, {', '.join(modules)}; "
        "sys.exit(any(m == 'colony' or m.startswith('colony.') for m in sys.modules))"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_every_public_name_resolves():
    missing = [name for name in firmware_protocol.__all__ if not hasattr(firmware_protocol, name)]
    assert missing == []
