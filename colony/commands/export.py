"""``colony export``: a recording (``.cds``) as a Minari dataset, a tidy Parquet or CSV table, or an MCAP file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from colony.commands.arguments import atomic_output, check_new_output

__all__ = ["add_parser", "run"]

FORMATS = ("minari", "parquet", "csv", "mcap")
MINARI_FOLDER = "minari_datasets"
"""Where ``--to minari`` writes without ``--out``: this folder beside the recording."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write a recording as a Minari dataset, a Parquet or CSV table, or MCAP")
    p.add_argument("recording", help="the .cds recording to export")
    p.add_argument("--to", required=True, choices=FORMATS,
                   help="minari: one episode per robot; parquet, csv: one row per robot per step; mcap: every "
                        "robot's scans, pose, wheel speeds, the map and diagnostics for Foxglove and ROS 2 (docs/bridge.md)")
    p.add_argument("--schema", choices=("foxglove", "ros2"), default=None,
                   help="mcap: foxglove (Foxglove's schemas, protobuf; the default) or ros2 (ROS 2 message types, CDR)")
    p.add_argument("--out", default=None,
                   help="parquet, csv, mcap: the file to write (default: RECORDING with the format's suffix); "
                        f"minari: the datasets folder, created if missing (default: {MINARI_FOLDER} beside "
                        "RECORDING; Minari's own ~/.minari only if given)")
    p.add_argument("--dataset-id", default=None,
                   help="minari: the dataset's id (default: colony/WORLD/RECORDING-v0)")
    p.add_argument("--force", action="store_true", help="replace an existing output (default: refuse it)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from colony.errors import ConfigError

    source = Path(args.recording)
    if args.to == "minari":
        from colony.export.minari_dataset import default_dataset_id, recording_env_spec, write_minari

        dataset = _loaded(source)
        dataset_id = args.dataset_id or default_dataset_id(dataset, source.stem)
        path = write_minari(dataset, dataset_id, args.out if args.out is not None else source.parent / MINARI_FOLDER,
                            force=args.force)
        root = path.parents[len(Path(dataset_id).parts) - 1]
        recover = ("; dataset.recover_environment() gives its env" if recording_env_spec(dataset) is not None
                   else "; a robots' recording carries no env spec")
        print(f"exported {len(dataset)} rows of {source} to Minari dataset {dataset_id!r} ({path}), one episode "
              f"per robot; load it with MINARI_DATASETS_PATH={root} and minari.load_dataset({dataset_id!r})"
              f"{recover}")
        return 0
    if args.dataset_id is not None:
        raise ConfigError("--dataset-id names a Minari dataset; it goes with --to minari")
    if args.schema is not None and args.to != "mcap":
        raise ConfigError("--schema chooses an MCAP file's message types; it goes with --to mcap")
    if args.to == "mcap":
        return _export_mcap(args, source)
    from colony.export.table import metadata_text, require_pyarrow, write_csv, write_parquet

    if args.to == "parquet":
        require_pyarrow()
    out = Path(args.out) if args.out is not None else source.with_suffix("." + args.to)
    check_new_output(out, force=args.force, inputs=(source,))
    dataset = _loaded(source)
    with atomic_output(out) as temporary:
        (write_parquet if args.to == "parquet" else write_csv)(dataset, temporary)
    written = [str(out)]
    if args.to == "csv":
        sidecar = out.with_name(out.name + ".json")
        with atomic_output(sidecar) as temporary:
            temporary.write_text(metadata_text(dataset))
        written.append(str(sidecar))
    print(f"exported {len(dataset)} rows of {source} to {' and '.join(written)}")
    return 0


def _export_mcap(args: argparse.Namespace, source: Path) -> int:
    from colony.export.mcap_file import map_note, placement_note, timeline_note, write_mcap
    from colony.logs.foxglove_messages import import_foxglove

    schema = args.schema or "foxglove"
    if schema == "foxglove":
        import_foxglove()  # refused before any file is claimed
    out = Path(args.out) if args.out is not None else source.with_suffix(".mcap")
    check_new_output(out, force=args.force, inputs=(source,))
    dataset = _loaded(source)
    for note in (timeline_note(dataset), map_note(dataset), placement_note(dataset)):
        if note is not None:
            print(f"colony export: note: {note}", file=sys.stderr)
    with atomic_output(out) as temporary:
        messages = write_mcap(dataset, temporary, schema=schema)
    print(f"exported {len(dataset)} rows of {source} to {out} ({messages} messages, {schema} schemas); "
          "open it in Foxglove (docs/bridge.md)")
    return 0


def _loaded(source: Path) -> Any:
    """The recording at ``source``, what it lacks told on stderr."""
    from colony.learning.dataset import load_dataset, load_notes

    dataset = load_dataset(source)
    for note in load_notes(str(source), dataset.metadata, len(dataset)):
        print(f"colony export: {note}", file=sys.stderr)
    return dataset
