"""Which visible-edge limit the count should count from (issue 16; hidden.COUNT_VISIBLE_EDGE).

For each picture of the robustness grid's appearances (``tests/independent_posts.py``, the
magnification sweep's seeds at R = 8.7 px, b given), the posts found are counted from each
``--limits`` fraction of their edge shown among the discs kept, and the count corrected by
the Poisson share that such a count leaves out (the two-step Monte Carlo of
``hidden_fraction_monte_carlo(..., count_visible=limit)`` and its border term, tabulated here
on a coarse grid of ``--mc-posts`` posts). Prints the corrected count against the truth per
picture and limit, then per density the range over the appearances and how many fall beyond
3 %.

Run::

    .venv/bin/python scripts/count_limit_experiment.py --snr 20
    .venv/bin/python scripts/count_limit_experiment.py --snr 10
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1] / "tests"
RADIUS_PX = 8.7


def correction_tables(limits, phis, n_posts: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``h`` and ``k`` per limit (rows) and density (columns), counted the two-step way."""
    from rollers.lattice.segmentation import hidden

    h = np.array(
        [
            [
                hidden.hidden_fraction_monte_carlo(
                    p, hidden.MIN_VISIBLE_EDGE, n_posts, seed, count_visible=v
                )
                for p in phis
            ]
            for v in limits
        ]
    )
    k = np.array(
        [
            [
                hidden.frame_hidden_monte_carlo(
                    p, hidden.MIN_VISIBLE_EDGE, n_posts, seed + 1, count_visible=v
                )
                for p in phis
            ]
            for v in limits
        ]
    )
    return h, k


def corrected(phi_count: float, phis, h_row, k_row, frame: float) -> float:
    """``phi = phi_count / (1 - h(phi) - k(phi) frame)`` with these tables, as hidden.py."""
    from rollers.lattice.segmentation import hidden

    def unseen(phi: float) -> float:
        return float(np.interp(phi, phis, h_row) + np.interp(phi, phis, k_row) * frame)

    return hidden.solve_uncounted(phi_count, unseen)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--snr", type=float, default=20.0, help="post step / noise sigma")
    parser.add_argument("--densities", type=float, nargs="+", default=[0.45, 0.75, 1.1])
    parser.add_argument("--limits", type=float, nargs="+", default=[0.03, 0.06, 0.10])
    parser.add_argument("--appearances", nargs="+", default=None, help="default: all")
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--mc-posts", type=int, default=60_000)
    args = parser.parse_args(argv)
    if not args.snr > 0 or not args.mc_posts > 0:
        parser.error("--snr and --mc-posts must be > 0")
    sys.path.insert(0, str(TESTS))
    import independent_posts as ip
    from rollers.lattice.segmentation import hidden, segment_posts

    phis = np.round(np.arange(0.1, 1.41, 0.1), 2)
    h, k = correction_tables(args.limits, phis, args.mc_posts, seed=11)
    names = args.appearances or list(ip.APPEARANCES)
    errors: dict[float, list[list[float]]] = {}
    for name in names:
        for rho in args.densities:
            appearance = dataclasses.replace(ip.APPEARANCES[name], snr=args.snr)
            seed = 7000 + int(RADIUS_PX) * 10 + int(rho * 100)
            truth = ip.render(appearance, rho, args.size, seed, radius=RADIUS_PX)
            result = segment_posts(
                truth.image, ip.PIXEL_UM, RADIUS_PX * ip.PIXEL_UM, progress=False
            )
            centres = np.asarray(result.centers_px).reshape(-1, 2)
            shown = hidden.visible_edge_fractions(centres, RADIUS_PX)
            frame = hidden.frame_ratio(truth.image.shape, RADIUS_PX)
            row = []
            for i, limit in enumerate(args.limits):
                n = int((result.inside & (shown >= limit)).sum())
                phi_count = n * math.pi * RADIUS_PX**2 / truth.image.size
                phi = corrected(phi_count, phis, h[i], k[i], frame)
                row.append(phi / truth.rho_pi_b2_true - 1)
            errors.setdefault(rho, []).append(row)
            cells = " ".join(
                f"{v:.2f}: {100 * e:+.1f}%" for v, e in zip(args.limits, row, strict=True)
            )
            print(f"{name} {rho} (snr {args.snr:g}): {cells}", flush=True)
    for rho, rows in sorted(errors.items()):
        table = np.array(rows)
        cells = "; ".join(
            f"{v:.2f}: {100 * table[:, i].min():+.1f} .. {100 * table[:, i].max():+.1f} % "
            f"({int((np.abs(table[:, i]) > 0.03).sum())} beyond 3 %)"
            for i, v in enumerate(args.limits)
        )
        print(f"rho pi b^2 {rho}, {len(rows)} pictures: {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
