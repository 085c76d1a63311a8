"""Recordings (``.cds``) as files other tools read: a tidy table (Parquet, CSV) and a Minari dataset.

:mod:`colony.export.table` turns a :class:`~colony.learning.dataset.Dataset` into one row per robot
per step (:func:`~colony.export.table.tidy_columns`) and writes it as Parquet or CSV;
:mod:`colony.export.minari_dataset` writes one Minari episode per robot (Minari has no
multi-agent format). ``colony export RECORDING.cds --to minari|parquet|csv`` runs them. Both need
pyarrow, Minari too for its format (``pip install -e '.[export]'`` in a checkout).
"""
