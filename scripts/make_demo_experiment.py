#!/usr/bin/env python
"""Render the bundled synthetic experiment (data/demo) or any synthetic experiment.

The generator is :mod:`rollers.simulate.demo`; this script is its command line.

Usage::

    .venv/bin/python scripts/make_demo_experiment.py            # data/demo (a few MB)
    .venv/bin/python scripts/make_demo_experiment.py --out DIR --densities 0.2 0.5 0.9 \\
        --size 512 --frames 2000 --rollers 60
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rollers.simulate.demo import SyntheticSettings, write_experiment

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(ROOT / "data" / "demo"))
    parser.add_argument("--densities", type=float, nargs="+", default=None)
    parser.add_argument("--size", type=int, default=None, help="frame side, px")
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--fps", type=float, default=None)
    parser.add_argument("--rollers", type=int, default=None)
    parser.add_argument("--suffix", default=None, help=".tif, .avi or .mp4")
    parser.add_argument("--seed", type=int, default=None)
    args = parser.parse_args(argv)
    overrides = {
        "densities": tuple(args.densities) if args.densities else None,
        "size_px": args.size,
        "n_frames": args.frames,
        "fps": args.fps,
        "n_rollers": args.rollers,
        "movie_suffix": args.suffix,
        "seed": args.seed,
    }
    settings = SyntheticSettings(**{k: v for k, v in overrides.items() if v is not None})
    path = write_experiment(settings, Path(args.out))
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
