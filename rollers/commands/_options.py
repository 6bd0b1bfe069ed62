"""Options that several commands share, defined once so their spelling and help agree."""

from __future__ import annotations

import argparse


def add_quiet_flag(parser: argparse.ArgumentParser, dest: str = "quiet") -> None:
    """Add ``-q/--quiet`` (alias ``--no-progress``): no progress bars.

    Bars are drawn only when stderr is a terminal; the flag also silences them there.
    """
    parser.add_argument(
        "-q",
        "--quiet",
        "--no-progress",
        dest=dest,
        action="store_true",
        help="no progress bars (they are shown only on a terminal anyway)",
    )
