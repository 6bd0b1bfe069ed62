"""Which posts the segmentation misses on synthetic pictures, and whether any fit could see them.

For every true post that :func:`lattice.segment_posts` misses (no found centre within
0.5 b, the score of ``tests/test_segment_density_grid.py``) this prints

* the fraction of its circumference outside every other true post (its exposed edge), and
* its *detection gain*: the drop of the exact picture model's squared misfit, in noise
  variances, when a disc is put at its true centre, the found discs within 2 b refitted
  both with and without it (so that the gain is the new disc's alone).

A miss whose gain at the true centre is below the segmentation's acceptance rule
(``ExactRules.split_chi2`` of ``lattice.segmentation.exact_stage``, 20 variances) is one
that no proposal could have kept; the summary line gives the recall if every miss with a
gain above 15 variances had been found too (an optimistic ceiling of this picture at this
noise).

Usage::

    .venv/bin/python scripts/segment_misses.py --rho-pi-b2 0.45 --seeds 1045 1046 1047
"""

from __future__ import annotations

import argparse

import numpy as np
from rollers.lattice.segmentation import exact_model, segment_posts
from rollers.lattice.segmentation.evaluate import match_posts as match
from rollers.lattice.segmentation.hidden import visible_edge_fractions
from rollers.simulate.post_image import poisson_post_picture as post_picture
from scipy.spatial import cKDTree

from rollers.core.reference import PIXEL_SIZE_UM as PIXEL_UM
from rollers.core.reference import POST_RADIUS_UM as B_UM

EXPOSED_BINS = (0.0, 0.01, 0.03, 0.10, 1.01)
GAIN_BINS = (-np.inf, 15.0, 30.0, np.inf)


def detection_gain(coverage, found, true_centre, radius, sigma, variance) -> float:
    """Misfit drop (noise variances) of one more disc at ``true_centre``, neighbours refitted."""
    tree = cKDTree(found)
    crop = exact_model.Crop(coverage, found, tree, true_centre[None], radius, sigma)
    local = crop.centres.copy()
    near = tree.query_ball_point(true_centre, 2.0 * radius)
    slots = np.array([int(np.flatnonzero(crop.members == j)[0]) for j in near], dtype=np.int64)
    without = crop.refit(local, slots) if len(slots) else crop.misfit(local)
    trial = np.vstack([local, true_centre])
    with_new = crop.refit(trial, np.append(slots, len(local)))
    return (without - with_new) / variance


def misses(rho_pi_b2: float, seed: int, size: int, snr: float) -> dict:
    picture = post_picture(rho_pi_b2, size, seed=seed, snr=snr)
    result = segment_posts(picture.image, PIXEL_UM, B_UM, progress=False)
    radius, truth, found = picture.radius_px, picture.centers_px, result.centers_px
    pairs = match(truth, found, 0.5 * radius)
    missed = np.setdiff1d(np.flatnonzero(picture.inside), pairs[:, 0])
    false = np.setdiff1d(np.flatnonzero(result.inside), pairs[:, 1])
    exposed = visible_edge_fractions(truth, radius, n_angles=2048)[missed]
    variance = result.info["noise"] ** 2
    sigma = result.info["psf_sigma"]
    gains = np.array(
        [detection_gain(result.coverage, found, truth[i], radius, sigma, variance) for i in missed]
    )
    nearest = cKDTree(found).query(truth[missed])[0] / radius if len(found) else []
    return {
        "centres": truth[missed],
        "nearest_found_b": np.asarray(nearest),
        "n_true": int(picture.inside.sum()),
        "n_found": int(result.inside.sum()),
        "n_missed": len(missed),
        "n_false": len(false),
        "exposed": exposed,
        "gains": gains,
    }


def report(rho_pi_b2: float, seed: int, numbers: dict, every_miss: bool = False) -> None:
    n_true, n_missed = numbers["n_true"], numbers["n_missed"]
    exposed_counts = np.histogram(numbers["exposed"], EXPOSED_BINS)[0]
    gain_counts = np.histogram(numbers["gains"], GAIN_BINS)[0]
    ceiling = 1.0 - gain_counts[0] / n_true
    print(
        f"rho pi b^2 {rho_pi_b2} seed {seed}: recall {1 - n_missed / n_true:.4f} "
        f"({n_missed} of {n_true} missed), precision "
        f"{1 - numbers['n_false'] / numbers['n_found']:.4f}; misses by exposed edge "
        f"<1% / 1-3% / 3-10% / >=10%: {' / '.join(map(str, exposed_counts))}; by gain at the "
        f"true centre <15 / 15-30 / >=30 variances: {' / '.join(map(str, gain_counts))}; "
        f"recall if every miss with gain >= 15 were found: {ceiling:.4f}",
        flush=True,
    )
    if every_miss:
        for centre, exposed, gain, nearest in zip(
            numbers["centres"],
            numbers["exposed"],
            numbers["gains"],
            numbers["nearest_found_b"],
            strict=True,
        ):
            print(
                f"  missed post at ({centre[0]:.1f}, {centre[1]:.1f}) px: exposed edge "
                f"{exposed:.3f}, gain {gain:.1f} variances, nearest found post {nearest:.2f} b"
            )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rho-pi-b2", type=float, default=0.45)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1045])
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--snr", type=float, default=20.0)
    parser.add_argument("--every-miss", action="store_true", help="a line per missed post")
    args = parser.parse_args(argv)
    for seed in args.seeds:
        numbers = misses(args.rho_pi_b2, seed, args.size, args.snr)
        report(args.rho_pi_b2, seed, numbers, args.every_miss)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
