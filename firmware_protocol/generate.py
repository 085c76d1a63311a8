"""``python -m firmware_protocol.generate``: the generator command, kept at its documented name.

The code lives in :mod:`firmware_protocol.codegen.generate`.
"""

import sys

from firmware_protocol.codegen.generate import PACKAGE_DIR, main, products, stale

__all__ = ["PACKAGE_DIR", "main", "products", "stale"]

if __name__ == "__main__":
    sys.exit(main())
