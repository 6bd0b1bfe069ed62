"""The ``rollers`` console command.

Each subcommand lives in its own module of :mod:`rollers.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the
parsed arguments and returning an exit code. Modules are discovered, so adding a command
touches no shared file.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys
import threading
import warnings
from collections.abc import Sequence

from rollers.core import InputError, __version__

DESCRIPTION = """\
Quincke rollers among random posts: track movies, segment post lattices, simulate the
model of Morin et al. and compute the paper's statistics.

Units: lengths in micrometres (um) or pixels (px) for experiments and in the interaction
range l for simulations; times in seconds (s), frames, or l/v0. Every table written says
its units in its metadata.

Exit status: 0 on success; 2 on bad input, with one line naming what was wrong, checked
before any work where it can be; 1 when the machine fails (disk full, out of memory);
130 when interrupted. Outputs are written atomically: nothing half-written is left.
"""


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every discovered subcommand."""
    parser = argparse.ArgumentParser(
        prog="rollers",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"rollers {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    import rollers.commands as commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"rollers.commands.{info.name}")
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code.

    0 on success, 2 on bad input (a one-line message naming it), 1 when the machine fails
    (disk full, out of memory: one line too), 130 when interrupted (Ctrl-C), 143 on
    SIGTERM (which unwinds as Ctrl-C does).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = _terminate_like_ctrl_c()
    shown = warnings.showwarning
    warnings.showwarning = _one_line_warning(args.command)
    try:
        return int(args.func(args) or 0)
    except InputError as error:
        print(f"rollers {args.command}: error: {error}", file=sys.stderr)
        return 2
    except _Terminated:
        print(f"rollers {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print(f"rollers {args.command}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"rollers {args.command}: error: out of memory", file=sys.stderr)
        return 1
    except OSError as error:
        # The machine's fault, not the input's (disk full, file vanished, device error):
        # one line and exit 1; outputs are atomic, so nothing half-written is left.
        print(f"rollers {args.command}: error: {_os_message(error)}", file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = shown
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _one_line_warning(command: str):
    """A ``warnings.showwarning`` that prints ``rollers COMMAND: warning: MESSAGE``.

    Warnings raised deep in the pipeline are advice to the user (drift, defaults assumed);
    Python's default format shows a source path and a code line instead of the command.
    """

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        print(f"rollers {command}: warning: {message}", file=file or sys.stderr)

    return show


def _os_message(error: OSError) -> str:
    if error.strerror and error.filename:
        return f"{error.filename}: {error.strerror}"
    return error.strerror or str(error) or type(error).__name__


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command is, so that it unwinds as Ctrl-C does: worker
    processes stopped, temporary files removed, nothing half-written left."""


def _terminate_like_ctrl_c():
    """Make SIGTERM raise :class:`_Terminated` (main thread only); return the old handler."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise _Terminated

    return signal.signal(signal.SIGTERM, handler)


if __name__ == "__main__":
    sys.exit(main())
