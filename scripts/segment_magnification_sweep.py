"""The robustness grid at other magnifications: posts of other radii in pixels (issue 16).

The grid of ``tests/test_segment_robustness.py`` draws posts of R = 8.7 px (b = 10 um at
1.15 um/px). A lab's objective may give 5 px (2 um/px) or 20 px (0.5 um/px). This script
renders the grid's appearances (``tests/independent_posts.py``, which shares no code with
the fitter) with posts of each ``--radii`` on a square picture holding about as many posts
as the grid's 512^2 (at least 256^2), segments them with ``b`` given (``--fit-radius``:
fitted, as ``rollers lattice`` does without ``--post-radius-um``), and prints one markdown
row per case with the issue's targets checked (the cases short of one name it), the
self-check's verdict on count against area (``densities_agree``), and, last,
how many cases meet every target per radius and density. ``--snr`` draws every appearance
with that post step over the noise sigma instead of its own (20): the posts and the noise
pattern stay those of the default run, only the noise amplitude changes.

Run::

    .venv/bin/python scripts/segment_magnification_sweep.py --radii 5 16 24 [--fit-radius]
    .venv/bin/python scripts/segment_magnification_sweep.py --radii 8.7 --snr 10
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"
DENSITIES = (0.1, 0.3, 0.45, 0.75, 1.1)


def picture_size(radius_px: float, grid_radius_px: float) -> int:
    """The side (a multiple of 64, >= 256) holding about the posts of a 512^2 grid picture."""
    return max(256, round(512 * radius_px / grid_radius_px / 64) * 64)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--radii", type=float, nargs="+", default=[5.0, 16.0, 24.0])
    parser.add_argument("--densities", type=float, nargs="+", default=list(DENSITIES))
    parser.add_argument("--appearances", nargs="+", default=None, help="default: all")
    parser.add_argument("--fit-radius", action="store_true", help="b not given: fitted")
    parser.add_argument(
        "--snr", type=float, default=None, help="post step / noise sigma (default: 20)"
    )
    args = parser.parse_args(argv)
    if args.snr is not None and not args.snr > 0:
        parser.error(f"--snr must be > 0, got {args.snr}")
    sys.path.insert(0, str(TESTS))
    import independent_posts as ip
    from rollers.lattice.segmentation import segment_posts

    names = args.appearances or list(ip.APPEARANCES)
    # per radius and density: (every target met, count short, self-check disagreed)
    tally: dict[tuple[float, float], list[tuple[bool, bool, bool]]] = {}
    print(
        "| R px | appearance | rho pi b^2 | true posts | recall of findable | precision | "
        "RMS px isolated / neighbour | corrected count | area vs union | self-check | b px | "
        "CPU s | short |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for radius in args.radii:
        size = picture_size(radius, ip.R_PX)
        for name in names:
            for rho in args.densities:
                seed = 7000 + int(radius) * 10 + int(rho * 100)
                appearance = ip.APPEARANCES[name]
                if args.snr is not None:
                    appearance = dataclasses.replace(appearance, snr=args.snr)
                truth = ip.render(appearance, rho, size, seed, radius=radius)
                cpu = time.process_time()
                b_um = None if args.fit_radius else radius * ip.PIXEL_UM
                result = segment_posts(truth.image, ip.PIXEL_UM, b_um, progress=False)
                cpu = time.process_time() - cpu
                numbers = ip.score(truth, result)
                missed = ip.shortfalls(numbers, rho)
                count_short = any(m.startswith("corrected count") for m in missed)
                tally.setdefault((radius, rho), []).append(
                    (not missed, count_short, not result.densities_agree)
                )
                print(
                    f"| {radius:g} | {name} | {rho} | {numbers['n_true']} | "
                    f"{numbers['recall_findable']:.4f} | {numbers['precision']:.4f} | "
                    f"{numbers['rms_isolated']:.3f} / {numbers['rms_neighboured']:.3f} | "
                    f"{100 * numbers['count_error']:+.1f}% | "
                    f"{100 * numbers['area_error_vs_union']:+.1f}% | "
                    f"{'agree' if result.densities_agree else 'DISAGREE'} | "
                    f"{result.b_um / ip.PIXEL_UM:.2f} | {cpu:.1f} | "
                    f"{'; '.join(missed) or '-'} |",
                    flush=True,
                )
    for (radius, rho), cases in sorted(tally.items()):
        passed = sum(case[0] for case in cases)
        short = [case[2] for case in cases if case[1]]
        others = [case[2] for case in cases if not case[1]]
        print(
            f"R {radius:g} px, rho pi b^2 {rho}: {passed} of {len(cases)} meet every target; "
            f"corrected count short in {len(short)}, the self-check disagreeing in "
            f"{sum(short)} of them and in {sum(others)} of the others"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
