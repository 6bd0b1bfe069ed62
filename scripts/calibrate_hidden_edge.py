"""Calibrate ``lattice.segmentation.hidden.MIN_VISIBLE_EDGE`` on synthetic post pictures.

The count correction assumes that :func:`lattice.segment_posts` counts as many posts as
show at least ``MIN_VISIBLE_EDGE`` of their circumference (``lattice.segmentation.hidden``).
That depends on the segmentation's rules, so it must be redone when they change. For
each picture (seeds ``1000 + 100 rho pi b^2 + k``, which the tests do not use) this prints
the edge fraction ``e*`` at which the count of posts showing more equals the count found,
and, for each candidate limit, the corrected density against the truth (the hidden
fraction from a seeded Monte Carlo, as the table in ``lattice.segmentation.hidden``).

Usage::

    .venv/bin/python scripts/calibrate_hidden_edge.py --densities 0.75 0.89 1.1 --pictures 2
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from rollers.lattice.segmentation import segment_posts
from rollers.lattice.segmentation.hidden import hidden_fraction_monte_carlo, visible_edge_fractions
from rollers.simulate.post_image import poisson_post_picture as post_picture

from rollers.core.reference import PIXEL_SIZE_UM as PIXEL_UM
from rollers.core.reference import POST_RADIUS_UM as B_UM

CANDIDATES = (0.005, 0.01, 0.015, 0.02, 0.03)


def picture_counts(rho_pi_b2: float, seed: int, size: int) -> dict:
    """True and found posts of one picture, and the exposed edge of every true post."""
    picture = post_picture(rho_pi_b2, size, seed=seed)
    result = segment_posts(picture.image, PIXEL_UM, B_UM, progress=False)
    exposed = visible_edge_fractions(picture.centers_px, picture.radius_px, n_angles=2048)
    per_area = math.pi * picture.radius_px**2 / (size * size)
    return {
        "exposed": exposed[picture.inside],
        "true": float(picture.inside.sum()) * per_area,
        "count": float(result.inside.sum()) * per_area,
    }


def corrected(count: float, grid: np.ndarray, hidden: np.ndarray) -> float:
    """Solve ``phi = count / (1 - h(phi))`` by fixed point, ``h`` interpolated."""
    phi = count
    for _ in range(100):
        phi = count / (1.0 - np.interp(phi, grid, hidden))
    return phi


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--densities", type=float, nargs="+", default=[0.75, 0.89, 1.1])
    parser.add_argument("--pictures", type=int, default=2, help="pictures per density")
    parser.add_argument("--size", type=int, default=1024)
    args = parser.parse_args(argv)
    pictures = []
    for rho_pi_b2 in args.densities:
        for k in range(args.pictures):
            seed = 1000 + round(100 * rho_pi_b2) + k
            numbers = picture_counts(rho_pi_b2, seed, args.size)
            found_fraction = numbers["count"] / numbers["true"]
            e_star = float(np.quantile(numbers["exposed"], 1.0 - min(found_fraction, 1.0)))
            print(f"rho pi b^2 {rho_pi_b2} seed {seed}: e* = {e_star:.4f}", flush=True)
            pictures.append((rho_pi_b2, seed, numbers))
    grid = np.round(np.arange(0.0, 1.6 * max(args.densities) + 0.051, 0.05), 2)
    for limit in CANDIDATES:
        hidden = np.array([hidden_fraction_monte_carlo(p, limit, 60_000, seed=11) for p in grid])
        errors = [
            corrected(numbers["count"], grid, hidden) / numbers["true"] - 1.0
            for _, _, numbers in pictures
        ]
        listed = ", ".join(f"{100 * e:+.1f}%" for e in errors)
        worst = 100 * max(abs(e) for e in errors)
        print(f"limit {limit:.3f}: corrected vs true {listed}; worst {worst:.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
