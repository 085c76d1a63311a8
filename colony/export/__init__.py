"""Recordings (``.cds``) as files other tools read: a tidy table (Parquet, CSV), a Minari dataset, MCAP.

:mod:`colony.export.table` turns a :class:`~colony.learning.dataset.Dataset` into one row per robot
per step (:func:`~colony.export.table.tidy_columns`) and writes it as Parquet or CSV;
:mod:`colony.export.minari_dataset` writes one Minari episode per robot (Minari has no
multi-agent format); :mod:`colony.export.mcap_file` writes an MCAP file for Foxglove or ROS 2 (the
channels of :mod:`colony.logs`). ``colony export RECORDING.cds --to minari|parquet|csv|mcap`` runs
them. Minari and Parquet need pyarrow, Minari too for its format (``pip install -e '.[export]'`` in a
checkout); CSV needs neither; MCAP needs the ``logs`` extra (``pip install -e '.[logs]'`` from a checkout).
"""
