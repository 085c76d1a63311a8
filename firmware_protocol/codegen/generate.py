"""Write or check the files produced from the schema table.

Usage::

    python -m firmware_protocol.generate          # rewrite colony.dbc, c/ and docs/protocol.md
    python -m firmware_protocol.generate --check  # exit 1 and name the stale files
    python -m firmware_protocol.generate --golden # rewrite golden/vectors.json (a deliberate act)
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from firmware_protocol.codegen.c_source import HEADER_NAME, SOURCE_NAME, header_text, source_text
from firmware_protocol.codegen.dbc import dbc_text
from firmware_protocol.codegen.document import protocol_page
from firmware_protocol.codegen.vectors import VECTORS_PATH, vectors_text

__all__ = ["PACKAGE_DIR", "products", "stale", "main"]

PACKAGE_DIR = Path(__file__).resolve().parents[1]
"""The ``firmware_protocol`` folder, which holds the generated files beside the code."""


def products(root: Path = PACKAGE_DIR.parent) -> dict[Path, str]:
    """Return every generated file under repository ``root`` with the text it must hold."""
    package = root / "firmware_protocol"
    return {
        package / "colony.dbc": dbc_text(),
        package / "c" / HEADER_NAME: header_text(),
        package / "c" / SOURCE_NAME: source_text(),
        root / "docs" / "protocol.md": protocol_page(),
    }


def stale(root: Path = PACKAGE_DIR.parent) -> list[Path]:
    """Return the generated files that are missing or differ from what the table produces."""
    return [
        path for path, text in products(root).items()
        if not path.is_file() or path.read_text(encoding="utf-8") != text
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """Write (or with ``--check`` verify) the generated files; return the exit status."""
    parser = argparse.ArgumentParser(prog="python -m firmware_protocol.generate", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report stale files")
    parser.add_argument("--golden", action="store_true", help="also rewrite the golden vectors")
    parser.add_argument("--root", type=Path, default=PACKAGE_DIR.parent, help="repository root")
    args = parser.parse_args(argv)
    if args.check:
        paths = stale(args.root)
        for path in paths:
            print(f"stale: {path} (run python -m firmware_protocol.generate)", file=sys.stderr)
        return 1 if paths else 0
    for path, text in products(args.root).items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path}")
    if args.golden:
        path = args.root / "firmware_protocol" / VECTORS_PATH.relative_to(PACKAGE_DIR)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(vectors_text(), encoding="utf-8")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
