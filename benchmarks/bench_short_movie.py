"""Issue 15 item 7: a short movie, whole ``rollers track`` against trackpy, side by side.

The stand-in for trackpy's walkthrough movie (``bulk_water``: 300 frames of ~640 x 480 px,
8-bit, ~100 one-micron beads dark on bright, 24 fps, 0.35 um/px), drawn by the renderer of
``tests/_beads.py`` (Airy spots, shot noise; not the project's roller renderer), then, each
as a fresh process and alternating round by round so the machine's load hits both alike:

- ``rollers track`` with the walkthrough's parameters (diameter 11, minmass, invert,
  search range 5, memory 3) and ``processes="auto"`` (one process: the movie is short);
- the same with ``--processes 2`` (what the worker-count rule avoids);
- ``rollers track`` at its defaults (diameter, minmass and search range measured);
- trackpy as its walkthrough runs it: ``tp.batch`` (its default ``processes="auto"``) and
  ``tp.link``, and the same with ``processes=1``;
- start-up alone: ``rollers --version`` and ``python -c "import trackpy"``.

Each engine runs at its own default threads; wall and CPU time (the child's user + system)
are printed, and the ratios of the medians. The features of ``rollers track`` and of
trackpy at the walkthrough's parameters are compared position by position (8-bit frames:
issue 15 item 6).

Run: ``.venv/bin/python benchmarks/bench_short_movie.py [--rounds 3] [--frames 300]``
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

PIXEL_UM, FPS, D_UM2_S = 0.35, 24.0, 0.4
SHAPE = (480, 640)
DIAMETER, MINMASS, SEARCH_PX, MEMORY = 11, 200, 5, 3


def write_movie(path: Path, n_frames: int, n_beads: int, seed: int) -> None:
    """Brownian beads with a drift (6.6 um over 300 frames), as 8-bit dark Airy spots."""
    import tifffile
    from _beads import brownian_tracks, render

    drift_px = (6.0 / PIXEL_UM / 300, 2.7 / PIXEL_UM / 300)
    truth = brownian_tracks(
        n_beads, n_frames, SHAPE, diffusion_px2=D_UM2_S / (PIXEL_UM**2 * FPS),
        drift_px=drift_px, seed=seed,
    )  # fmt: skip
    frames = render(
        truth, SHAPE, spot="airy", size_px=4.0, contrast=-45.0, photons=6.0, seed=seed + 1
    )
    tifffile.imwrite(path, frames)


def trackpy_code(movie: Path, out: Path, processes: str) -> str:
    return f"""
import warnings, tifffile, trackpy
trackpy.quiet(); warnings.simplefilter("ignore")
if __name__ == "__main__":
    frames = tifffile.imread({str(movie)!r})
    features = trackpy.batch(frames, {DIAMETER}, minmass={MINMASS}, invert=True,
                             processes={processes})
    trackpy.link(features, {SEARCH_PX}, memory={MEMORY}).to_parquet({str(out)!r})
"""


def commands(movie: Path, work: Path) -> dict[str, list[str]]:
    rollers = str(Path(sys.executable).with_name("rollers"))
    track = [rollers, "track", str(movie), "--pixel-size", str(PIXEL_UM), "--fps", str(FPS)]
    track += ["--invert", "-q"]
    given = ["--diameter", str(DIAMETER), "--minmass", str(MINMASS)]
    given += ["--search-range", str(SEARCH_PX), "--memory", str(MEMORY)]
    return {
        "rollers track (auto: 1 process)": [*track, *given, "-o", str(work / "ours.parquet")],
        "rollers track --processes 2": [
            *track,
            *given,
            "--processes",
            "2",
            "-o",
            str(work / "ours2.parquet"),
        ],
        "rollers track (its defaults)": [*track, "-o", str(work / "defaults.parquet")],
        "trackpy batch+link (auto)": [
            sys.executable,
            "-c",
            trackpy_code(movie, work / "tp.parquet", "'auto'"),
        ],
        "trackpy batch+link (1 process)": [
            sys.executable,
            "-c",
            trackpy_code(movie, work / "tp1.parquet", "1"),
        ],
        "start-up: rollers --version": [rollers, "--version"],
        "start-up: import trackpy": [sys.executable, "-c", "import trackpy"],
    }


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def compare_features(ours_path: Path, theirs_path: Path) -> None:
    """Positions of both tables, matched frame by frame in sorted order."""
    ours = pd.read_parquet(ours_path)
    theirs = pd.read_parquet(theirs_path)
    counts = ours.groupby("frame").size().sub(theirs.groupby("frame").size(), fill_value=0)
    print(
        f"  features: ours {len(ours)}, trackpy {len(theirs)}; frames whose count differs: "
        f"{int((counts != 0).sum())} of {counts.size}"
    )
    if len(ours) == len(theirs) and not counts.any():
        key = ["frame", "y", "x"]
        a = ours.sort_values(key)[["y", "x", "mass"]].to_numpy()
        b = theirs.sort_values(key)[["y", "x", "mass"]].to_numpy()
        print(
            f"  largest difference: position {np.abs(a[:, :2] - b[:, :2]).max():.3g} px, "
            f"mass {np.abs(a[:, 2] / b[:, 2] - 1).max():.3g} relative (our table stores it "
            f"as float32); trajectories: ours "
            f"{ours['particle'].nunique()}, trackpy {theirs['particle'].nunique()}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--beads", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-short-") as folder:
        work = Path(folder)
        movie = work / "beads.tif"
        write_movie(movie, args.frames, args.beads, args.seed)
        runs = commands(movie, work)
        print(
            f"{args.frames} frames of {SHAPE[1]} x {SHAPE[0]} px, 8-bit, {args.beads} dark "
            f"beads (tests/_beads.py); {args.rounds} rounds, each command a fresh process"
        )
        wall: dict[str, list[float]] = {name: [] for name in runs}
        cpu: dict[str, list[float]] = {name: [] for name in runs}
        for _ in range(args.rounds):
            for name, command in runs.items():
                start, start_cpu = time.perf_counter(), children_cpu()
                subprocess.run(command, check=True, capture_output=True)
                wall[name].append(time.perf_counter() - start)
                cpu[name].append(children_cpu() - start_cpu)
        for name in runs:
            print(
                f"  {name:32s} wall {' '.join(f'{v:5.1f}' for v in wall[name])} s, "
                f"CPU {' '.join(f'{v:5.1f}' for v in cpu[name])} s"
            )
        median = {name: float(np.median(v)) for name, v in wall.items()}
        ours = median["rollers track (auto: 1 process)"]
        for name in runs:
            if name.startswith("trackpy") or name.endswith("2"):
                print(f"  median wall {name} / rollers track (auto): {median[name] / ours:.2f}x")
        compare_features(work / "ours.parquet", work / "tp.parquet")


if __name__ == "__main__":
    main()
