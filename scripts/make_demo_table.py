"""Make data/demo_tracks.parquet: the small bundled table that `rollers analyze` runs on.

Persistent constant-speed rollers without obstacles, in physical units, like one short
movie of the reference experiment (docs/design.md section 2): 188 frames/s, v0 = 240 um/s,
rotational diffusivity D = 1.5 1/s, starting in a 2.4 mm square. The observation window
(metadata) is the square bounding box of all positions, so that no trajectory is cut by
it: a window that cuts trajectories biases the long-lag statistics towards the rollers
that stay in it (those that turn more). 1% of
the detections are dropped at random, plus 40 runs of 5-40 lost frames, and positions
carry 0.05 um of localisation noise, so the table has the gaps of real tracking.
Seeded: the same file every time.

Expected statistics (exact for the walk, docs/design.md section 3): v0 = 240 um/s,
VACF(t) = exp(-D t) so D_half = D / ln 2 = 2.16 1/s and D_fit = 1.5 1/s.

Usage: python scripts/make_demo_table.py [OUT.parquet]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from rollers.analysis import make_table, write_table
from rollers.analysis.theory import walkers

N_ROLLERS = 40
N_FRAMES = 2256  # 12 s
FPS = 188.0
V0 = 240.0  # um/s
D = 1.5  # 1/s
FIELD = 2400.0  # um
NOISE = 0.05  # um
DROP = 0.01
N_LOST = 40
SEED = 20170623


def make_demo_table(seed: int = SEED) -> pd.DataFrame:
    """The demo trajectory table (um, s)."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / FPS
    x, y, _ = walkers(N_ROLLERS, N_FRAMES - 1, step=V0 * dt, D=D, dt=dt, seed=rng, start_box=FIELD)
    x = x + rng.normal(0.0, NOISE, x.shape)
    y = y + rng.normal(0.0, NOISE, y.shape)
    frame = np.broadcast_to(np.arange(N_FRAMES), x.shape)
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(N_ROLLERS), N_FRAMES),
            "frame": frame.ravel(),
            "x": x.ravel(),
            "y": y.ravel(),
        }
    )
    keep = rng.random(len(raw)) >= DROP
    # Runs of lost detections (blinking, crossings): N_LOST runs of 5-40 frames.
    for _ in range(N_LOST):
        start = int(rng.integers(0, len(raw)))
        keep[start : start + int(rng.integers(5, 41))] = False
    raw = raw[keep]
    table = make_table(
        raw,
        length_unit="um",
        time_unit="s",
        dt=dt,
        fps=FPS,
        window=_window(raw),
        source="scripts/make_demo_table.py (synthetic persistent rollers, no obstacles)",
        params={
            "n_rollers": N_ROLLERS,
            "n_frames": N_FRAMES,
            "fps": FPS,
            "v0": V0,
            "D": D,
            "field_um": FIELD,
            "noise_um": NOISE,
            "drop_fraction": DROP,
            "seed": seed,
            "a": 2.4,
            "b": 10.0,
        },
    )
    return table


def _window(raw: pd.DataFrame, step: float = 100.0) -> tuple[float, float, float, float]:
    """Bounding box of the positions, rounded out to ``step`` and made square."""
    lo = np.floor(min(raw["x"].min(), raw["y"].min()) / step) * step
    hi = np.ceil(max(raw["x"].max(), raw["y"].max()) / step) * step
    return (float(lo), float(hi), float(lo), float(hi))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "out",
        nargs="?",
        type=Path,
        default=Path(__file__).parents[1] / "data/demo_tracks.parquet",
        help="where to write the table (default: data/demo_tracks.parquet)",
    )
    out = parser.parse_args(argv).out
    table = make_demo_table()
    write_table(table, out)
    print(
        f"wrote {out} ({len(table)} rows, {table['particle'].nunique()} rollers, "
        f"{out.stat().st_size / 1e6:.2f} MB)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
