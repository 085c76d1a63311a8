"""Files produced from the layout table: ``colony.dbc``, the firmware's C sources, ``docs/protocol.md``, golden vectors.

The products live beside the package code (``firmware_protocol/colony.dbc``, ``c/``, ``golden/``)
where firmware builds and CAN tools look for them; ``python -m firmware_protocol.generate``
rewrites them, ``--check`` says which are stale.
"""
