"""The subcommands of the ``colony`` console script, one module each.

Each module has ``add_parser(subparsers)``, which declares the command and its flags (every flag
with its unit and default), and ``run(args) -> int``. :mod:`colony.cli` puts them together.
"""
