"""The ``--live`` flags of ``colony render``, ``colony record`` and the collection tool, and the view they open."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from colony.commands.arguments import check_new_output, integer_at_least, positive_number
from colony.errors import ConfigError
from colony.logs.live import DEFAULT_HOST, DEFAULT_PORT, LiveView
from colony.logs.steps import Scene

__all__ = ["add_live_flags", "live_speed", "open_live"]

_OPTIONS = ("live_host", "live_port", "live_mcap", "live_wait", "live_speed")


def add_live_flags(parser: argparse.ArgumentParser, *, simulated: bool) -> None:
    """``--live`` and its options; ``simulated`` adds ``--live-speed`` (a link keeps its own pace)."""
    group = parser.add_argument_group("live view in Foxglove (docs/bridge.md)")
    group.add_argument("--live", action="store_true",
                       help="stream the run to Foxglove over a WebSocket: the channels of an MCAP export "
                            "(default: no live view)")
    group.add_argument("--live-host", default=None,
                       help=f"address the live view listens on (default {DEFAULT_HOST}: this machine only; "
                            "0.0.0.0 shows the run to every machine that can reach the port)")
    group.add_argument("--live-port", type=integer_at_least(0, 65535), default=None,
                       help=f"its port (default {DEFAULT_PORT}; 0 picks a free one, printed when it starts)")
    group.add_argument("--live-mcap", default=None, metavar="PATH",
                       help="also write what is streamed as an MCAP file, refusing an existing one unless --force "
                            "(default: none)")
    group.add_argument("--live-wait", type=positive_number, default=None, metavar="SECONDS",
                       help="wait up to SECONDS, s, for a Foxglove client to subscribe before the run starts "
                            "(default: start at once)")
    if simulated:
        group.add_argument("--live-speed", type=positive_number, default=None,
                           help="pace of a live run, times real time: step k is shown at k * dt / SPEED s (default 1)")


def live_speed(args: argparse.Namespace) -> float:
    """The pace a live simulated run goes at, times real time."""
    return 1.0 if getattr(args, "live_speed", None) is None else float(args.live_speed)


def open_live(args: argparse.Namespace, scene: Scene, *, prog: str) -> LiveView | None:
    """The live view the flags ask for (None without ``--live``); says where it is, and waits if asked.

    Raises:
        ConfigError: a ``--live-*`` option without ``--live``, or ``--live-mcap`` exists (without ``--force``).
    """
    if not args.live:
        given = [name for name in _OPTIONS if getattr(args, name, None) is not None]
        if given:
            raise ConfigError(f"--{given[0].replace('_', '-')} sets up the live view; give --live too")
        return None
    force = bool(getattr(args, "force", False))
    if args.live_mcap is not None:
        check_new_output(Path(args.live_mcap), force=force, flag="--live-mcap")
    view = LiveView(scene, host=args.live_host or DEFAULT_HOST,
                    port=DEFAULT_PORT if args.live_port is None else args.live_port,
                    mcap=args.live_mcap, overwrite=force)
    print(f"{prog}: live view at {view.url}: in Foxglove, Open connection, Foxglove WebSocket, this URL", flush=True)
    if args.live_wait is not None and not view.wait_for_client(args.live_wait):
        print(f"{prog}: no Foxglove client subscribed within {args.live_wait:g} s; starting anyway", file=sys.stderr)
    return view
