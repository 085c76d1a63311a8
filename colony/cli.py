"""The ``colony`` command: reproduce the paper, render worlds, record data, train controllers."""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

from colony.commands import calibrate, evolve, export, gap, mock_robots, record, render, reproduce, study, train
from colony.commands.arguments import integer_at_least, load_controller, positive_number, recorded_robot
from colony.errors import ColonyError
from colony.memory import out_of_memory
from colony import threads

__all__ = ["main", "load_controller", "integer_at_least", "positive_number", "recorded_robot"]

COMMANDS = (reproduce, study, render, record, train, evolve, export, mock_robots, calibrate, gap)
"""The subcommand modules, in the order ``colony --help`` lists them."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="colony", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``colony`` console script; returns the exit status.

    Interrupted (Ctrl-C), a command cleans up and returns 130; run as the program (``argv``
    None), it then ignores further Ctrl-C, so that one pressed again while the interpreter
    exits changes neither the status nor the terminal's output.
    """
    args = _parser().parse_args(argv)
    try:
        # The compute-heavy commands have --threads: one budget for the run and its workers.
        with threads.budget(getattr(args, "threads", None)):
            return int(args.run(args))
    except ColonyError as err:
        print(f"colony {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a disk that filled up or a file that vanished mid-run
        print(f"colony {args.command}: error: {err}", file=sys.stderr)
        return 2
    except MemoryError as err:  # an allocation no estimate foresaw: still one line, not a traceback
        print(f"colony {args.command}: error: {out_of_memory(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if argv is None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(f"colony {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
