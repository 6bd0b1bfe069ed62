"""Where ``segment_posts`` spends its time (issue 16 item 4): CPU seconds per stage.

Renders the bench picture of ``benchmarks/bench_segment.py`` (``poisson_post_picture``,
seed 100 x rho pi b^2, b = 10 um at 1.15 um/px), compiles the kernels on a 256^2 crop, then
segments the picture once with a CPU-time accumulator around the stages of
``rollers.lattice.segmentation.segment`` and a few kernels inside them (indented; their
time is also in their caller's), and counts the fast model's disc visits (one Gauss-Newton
step of one centre in a Gauss-Seidel sweep). One thread per engine, as in the bench.

Run: ``.venv/bin/python benchmarks/profile_segment.py --size 2048 --density 1.1``.
"""

from __future__ import annotations

import argparse
import os

for _name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import time  # noqa: E402
from collections import defaultdict  # noqa: E402

STAGES = (
    "flatten_illumination",
    "hough_seeds",
    "refine",
    "remove_weak",
    "proposals",
    "split_pairs",
    "learn_profile",
    "covered_area",
    "merge_close_pairs",
)
KERNELS = ("sweep_centres", "log_free_map", "split_gains")


def main(argv: list[str] | None = None) -> int:
    """Print the CPU seconds and calls of each stage, largest first."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--density", type=float, default=1.1)
    args = parser.parse_args(argv)
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:
        pass
    from rollers.lattice.segmentation import fast_fit, segment
    from rollers.simulate.post_image import poisson_post_picture

    seconds: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)
    visits = [0]

    def timed(module, name, label):
        inner = getattr(module, name)

        def wrapper(*a, **k):
            start = time.process_time()
            try:
                return inner(*a, **k)
            finally:
                seconds[label] += time.process_time() - start
                calls[label] += 1

        setattr(module, name, wrapper)

    for name in STAGES:
        timed(segment, name, name)
    for name in ("exact_polish", "calibrated_rules", "exact_refit"):
        timed(segment.exact_stage, name, name)
    for name in ("fit_psf_sigma", "fit_radius"):
        timed(segment.exact_model, name, name)
    sweep = fast_fit.model.sweep_centres

    def counted(centres, active, radius, s, cobs, logfree, order, *rest):
        visits[0] += len(order)
        return sweep(centres, active, radius, s, cobs, logfree, order, *rest)

    fast_fit.model.sweep_centres = counted
    for name in KERNELS:
        timed(fast_fit.model, name, "  " + name)
    for name in ("_gain_peaks", "hough_seeds"):
        timed(fast_fit, name, "  proposals: " + name.strip("_"))

    picture = poisson_post_picture(args.density, args.size, seed=int(100 * args.density))
    segment.segment_posts(picture.image[:256, :256].copy(), 1.15, 10.0)  # compile
    seconds.clear()
    calls.clear()
    visits[0] = 0
    start = time.process_time()
    result = segment.segment_posts(picture.image, 1.15, 10.0, progress=False)
    total = time.process_time() - start
    print(
        f"{args.size}^2 at rho pi b^2 = {args.density}: {total:.1f} s CPU, "
        f"{result.lattice.n} posts, {visits[0]} disc visits (threads 1)"
    )
    for label, value in sorted(seconds.items(), key=lambda item: -item[1]):
        print(f"{label:32s} {value:7.2f} s  {calls[label]:4d} calls")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
