"""Segmentation against truth over the densities of the experiment (issue 5).

rho pi b^2 = 0.1 ... 1.1 on 1024 x 1024 synthetic bright-field pictures (b = 10 um at
1.15 um/px, PSF 1 px, illumination gradient 0.3 and vignetting 0.1, SNR 20), three pictures
per density (seeds 100 rho pi b^2 + 0, 1, 2), scored over all their posts together. Slow:
run with ``pytest -m slow tests/test_segment_density_grid.py -s`` (prints each picture and
the pooled figures).

The raw count misses the posts that others hide almost entirely (no picture shows them:
~4% of all posts at rho pi b^2 = 0.89, ~8% at 1.1, Poisson geometry), so it is a target
only up to 0.75; the count corrected for them (``rho_pi_b2_corrected``,
lattice.segmentation.hidden) and -ln(1 - covered) are tested at every density.
"""

import math

import pytest
from rollers.lattice.segmentation import segment_posts
from rollers.lattice.segmentation.evaluate import segmentation_score as score
from rollers.simulate.post_image import poisson_post_picture as post_picture

from rollers.core.reference import PIXEL_SIZE_UM as PIXEL_UM
from rollers.core.reference import POST_RADIUS_UM as B_UM

DENSITIES = (0.1, 0.3, 0.45, 0.75, 0.89, 1.1)
SIZE = 1024
# three pictures per density, pooled: one 1024^2 picture holds ~2000 posts at 0.45, and its
# recall scatters by ~0.5 points from picture to picture (which posts hide which), more
# than the distance of the targets
SEED_OFFSETS = (0, 1, 2)
_CACHE: dict = {}


def _pooled(per_picture: list[dict]) -> dict:
    """Recall, precision and RMS over all posts of the pictures; densities averaged."""

    def total(key: str) -> float:
        return float(sum(numbers[key] for numbers in per_picture))

    def rms(kind: str) -> float:
        weights = [numbers[f"n_{kind}"] for numbers in per_picture]
        if sum(weights) == 0:
            return math.nan
        squares = [
            w * numbers[f"rms_{kind}"] ** 2
            for w, numbers in zip(weights, per_picture, strict=True)
            if w
        ]
        return math.sqrt(sum(squares) / sum(weights))

    pooled = {
        "n_true": total("n_true"),
        "n_found": total("n_found"),
        "recall": total("n_matched_true") / max(total("n_true"), 1),
        "precision": total("n_matched_found") / max(total("n_found"), 1),
        "rms_isolated": rms("isolated"),
        "rms_overlapping": rms("overlapping"),
        "n_isolated": total("n_isolated"),
    }
    for key in ("rho_pi_b2_true", "rho_pi_b2_count", "rho_pi_b2_corrected"):
        pooled[key] = total(key) / len(per_picture)
    for key in ("rho_pi_b2_covered_true", "rho_pi_b2_covered"):
        pooled[key] = total(key) / len(per_picture)
    return pooled


def _scored(rho_pi_b2: float) -> dict:
    if rho_pi_b2 not in _CACHE:
        per_picture = []
        for offset in SEED_OFFSETS:
            seed = round(100 * rho_pi_b2) + offset
            picture = post_picture(rho_pi_b2, SIZE, seed=seed)
            result = segment_posts(picture.image, PIXEL_UM, B_UM)
            per_picture.append(score(picture, result))
            _print(f"rho pi b^2 = {rho_pi_b2}, seed {seed}", per_picture[-1])
        _CACHE[rho_pi_b2] = _pooled(per_picture)
        _print(f"rho pi b^2 = {rho_pi_b2}, pooled", _CACHE[rho_pi_b2])
    return _CACHE[rho_pi_b2]


def _print(label: str, numbers: dict) -> None:
    print(
        f"\n{label}: n_true {numbers['n_true']:.0f}, found {numbers['n_found']:.0f}, "
        f"recall {numbers['recall']:.4f}, precision {numbers['precision']:.4f}, rms "
        f"isolated {numbers['rms_isolated']:.3f} px, overlapping "
        f"{numbers['rms_overlapping']:.3f} px; rho pi b^2 true {numbers['rho_pi_b2_true']:.4f}"
        f" count {numbers['rho_pi_b2_count']:.4f} "
        f"corrected {numbers['rho_pi_b2_corrected']:.4f}"
        f" | -ln(1-covered) true "
        f"{numbers['rho_pi_b2_covered_true']:.4f} measured {numbers['rho_pi_b2_covered']:.4f}"
    )


RECALL_CASES = DENSITIES
# the raw count misses the posts that others hide whole (~4% at 0.89, ~8% at 1.1, Poisson
# geometry): it is a target only up to 0.75; above, the corrected count is (tested below)
COUNT_CASES = (0.1, 0.3, 0.45, 0.75)


@pytest.mark.slow
@pytest.mark.parametrize("rho_pi_b2", RECALL_CASES)
def test_recall_and_precision(rho_pi_b2):
    numbers = _scored(rho_pi_b2)
    target = 0.99 if rho_pi_b2 <= 0.45 else 0.90
    if rho_pi_b2 in (0.75, 0.89):
        target = 0.90  # the issue sets 0.99 up to 0.45 and 0.90 at 1.1; in between, 0.90
    assert numbers["recall"] >= target, numbers
    assert numbers["precision"] >= target, numbers


@pytest.mark.slow
@pytest.mark.parametrize("rho_pi_b2", DENSITIES)
def test_centre_errors(rho_pi_b2):
    numbers = _scored(rho_pi_b2)
    assert numbers["n_isolated"] >= 10, numbers  # 1024^2 pictures hold isolated posts
    assert numbers["rms_isolated"] <= 0.15, numbers
    assert numbers["rms_overlapping"] <= 0.75, numbers


@pytest.mark.slow
@pytest.mark.parametrize("rho_pi_b2", COUNT_CASES)
def test_density_from_count_within_3_percent(rho_pi_b2):
    numbers = _scored(rho_pi_b2)
    assert numbers["rho_pi_b2_count"] == pytest.approx(numbers["rho_pi_b2_true"], rel=0.03)


@pytest.mark.slow
@pytest.mark.parametrize("rho_pi_b2", DENSITIES)
def test_density_from_covered_area_within_3_percent(rho_pi_b2):
    """-ln(1 - covered) measured vs the same quantity of the true disc union: the
    segmentation error. (Its scatter around the count, a property of Poisson posts in a
    finite picture, is printed beside it.)"""
    numbers = _scored(rho_pi_b2)
    assert numbers["rho_pi_b2_covered"] == pytest.approx(
        numbers["rho_pi_b2_covered_true"], rel=0.03
    )
    # and against the true density itself (count of true centres), as the issue asks
    assert numbers["rho_pi_b2_covered"] == pytest.approx(numbers["rho_pi_b2_true"], rel=0.03)


@pytest.mark.slow
@pytest.mark.parametrize("rho_pi_b2", DENSITIES)
def test_density_from_corrected_count_within_3_percent(rho_pi_b2):
    """The count corrected for the posts no picture shows (Poisson geometry, posts with
    < 1% of their edge exposed) against the true density."""
    numbers = _scored(rho_pi_b2)
    assert numbers["rho_pi_b2_corrected"] == pytest.approx(numbers["rho_pi_b2_true"], rel=0.03)
