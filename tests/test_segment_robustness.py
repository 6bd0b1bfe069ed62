"""Segmentation on pictures NOT drawn by the fitter's model (issue 16).

The pictures come from ``independent_posts`` (its docstring: exact distance to the union,
edges of their own shape, halos, domed and dark-centred interiors, uneven light, dust,
defocus, 8-bit JPEG, bright and dark posts, a roller movie's temporal median), which shares
no code with the segmentation or with ``rollers.simulate.post_image``. Targets, per
appearance and density: precision >= 0.99 (one found disc per true post within b/2,
interior posts), recall >= 0.99 up to rho pi b^2 = 0.45 and >= 0.95 at 1.1 (of the posts
that show at least 3% of their edge: the others no picture shows, and the raw recall,
printed beside it, cannot pass that ceiling: 0.90-0.94 at 1.1 on 512^2), centre RMS
<= 0.15 px for isolated posts and <= 0.75 px for posts with a neighbour within 2b, the
corrected count within 3% of the true density and -ln(1 - covered) within 2%.

The area estimate is compared with the true union's -ln(1 - covered): a 512^2 picture's
covered fraction scatters by ~1.5% around the density of its own centres, which is no
error of the segmentation (the table prints both). The default suite runs a few
appearances on 320^2 pictures; the grid of every appearance and density on 512^2 pictures
is slow: ``pytest -m slow tests/test_segment_robustness.py -s`` prints the table (measured:
docs/segmentation_robustness.md).
"""

from __future__ import annotations

import independent_posts as ip
import pytest
from rollers.lattice.segmentation import segment_posts


def _short(name, rho_pi_b2, seed, measured):
    """A case short of the issue's target: kept as the target, strict xfail, with the
    number measured (2026-12-17)."""
    mark = pytest.mark.xfail(strict=True, reason=measured)
    return pytest.param(name, rho_pi_b2, seed, marks=mark)


FAST_CASES = (
    # 2 of 189 missed until session 11: a pair 0.13 b apart showing 15% of its edge, and a
    # post hidden whole (of the posts showing >= 3% of their edge, 0.9947). Since the discs
    # are placed on the exact model before the exact rounds (exact_refit) a third: a post
    # 0.55 b from its neighbour at the picture's top border, showing 10 % of its edge, which
    # the first exact round split off before and no longer tries (its neighbourhood moved)
    _short("two-blur-rim", 0.45, 31, "recall of the findable posts 0.9894 (2 of 188 missed)"),
    ("dark-centre", 0.45, 32),
    # 3 nearly coincident false pairs (0.08-0.18 b) where the trails of slow rollers
    # (0.6-0.9 px per frame, 41 frames) cross posts in the median: a pair explains the
    # streak as well as a true pair would (gain 30-92 variances). The same picture with one
    # roller: precision 1.0000
    _short("movie-median", 0.45, 33, "precision 0.9830 (3 false of 176)"),
    ("jpeg-8bit", 0.3, 34),
)
_CACHE: dict = {}


def _picture(name: str, rho_pi_b2: float, size: int, seed: int):
    if name == "movie-median":
        return ip.render_movie_median(rho_pi_b2, size, seed)
    return ip.render(name, rho_pi_b2, size, seed)


def _scored(name: str, rho_pi_b2: float, size: int, seed: int) -> dict:
    key = (name, rho_pi_b2, size, seed)
    if key not in _CACHE:
        truth = _picture(name, rho_pi_b2, size, seed)
        result = segment_posts(truth.image, ip.PIXEL_UM, ip.B_UM, progress=False)
        _CACHE[key] = ip.score(truth, result)
        _print(key, _CACHE[key])
    return _CACHE[key]


def _print(key, numbers: dict) -> None:
    name, rho_pi_b2, size, seed = key
    print(
        f"\n| {name} | {rho_pi_b2} | {numbers['n_true']} | {numbers['recall']:.4f} "
        f"(findable {numbers['recall_findable']:.4f}, ceiling {numbers['recall_ceiling']:.4f}) | "
        f"{numbers['precision']:.4f} | {numbers['rms_isolated']:.3f} / "
        f"{numbers['rms_neighboured']:.3f} | {numbers['n_found']} found, raw count "
        f"{100 * (numbers['rho_pi_b2_count'] / numbers['rho_pi_b2_true'] - 1):+.1f}%, "
        f"corrected {100 * numbers['count_error']:+.1f}% | "
        f"{100 * numbers['area_error']:+.1f}% ({100 * numbers['area_error_vs_union']:+.1f}% "
        f"vs union) | {size}^2 seed {seed}"
    )


def _check(numbers: dict, rho_pi_b2: float, area_key: str) -> None:
    # recall is of the posts a picture shows (>= 3% of their edge; the raw recall, printed,
    # cannot pass the ceiling set by the posts hidden whole)
    missed = ip.shortfalls(numbers, rho_pi_b2, area_key)
    assert not missed, (missed, numbers)


@pytest.mark.parametrize(("name", "rho_pi_b2", "seed"), FAST_CASES)
def test_posts_of_other_appearances(name, rho_pi_b2, seed):
    _check(_scored(name, rho_pi_b2, 320, seed), rho_pi_b2, "area_error_vs_union")


def test_small_posts_learn_their_own_profile():
    # posts of R = 5 px (b = 10 um at 2 um/px) with an erf edge of 1.7 px: on 320^2 the
    # clean pixels per 0.25 px bin of the edge were fewer than 40, the learned profile was
    # zero there, and the exact stage split 260 of 560 posts (precision 0.745, count +33 %)
    truth = ip.render("erf-wide", 0.45, 320, seed=7095, radius=5.0)
    result = segment_posts(truth.image, ip.PIXEL_UM, 5.0 * ip.PIXEL_UM, progress=False)
    numbers = ip.score(truth, result)
    print(numbers)
    assert numbers["precision"] >= 0.99, numbers
    assert result.info["exact_split"] < 0.1 * numbers["n_true"], result.info


@pytest.mark.parametrize("name", ["defocus", "jpeg-8bit"])
def test_small_dense_posts_learn_a_profile_beside_their_neighbours(name):
    # R = 5 px at rho pi b^2 = 0.75 on 320^2: no post stands 3.4 R from all others, no
    # profile was learned, and single posts were split (precision 0.920 / 0.937, corrected
    # count +7.6 / +5.6 %); the profile is now learned beyond the others' blurred edges
    truth = ip.render(name, 0.75, 320, seed=7125, radius=5.0)
    result = segment_posts(truth.image, ip.PIXEL_UM, 5.0 * ip.PIXEL_UM, progress=False)
    numbers = ip.score(truth, result)
    print(numbers, result.info["profile_posts"])
    assert result.info["profile_halo_margin"] == 0.0
    assert numbers["precision"] >= 0.97, numbers
    assert abs(numbers["count_error"]) <= 0.03, numbers


@pytest.mark.parametrize("name", ["halo", "erf-wide"])
def test_fitted_radius_is_read_on_the_edges(name):
    # b not given (rollers lattice without --post-radius-um): the blurred-disc fit gave
    # 9.02 / 8.94 px for 8.70 (halo, erf-wide at rho pi b^2 = 0.1), and the area estimate,
    # read at that radius, +7.7 / +5.7 %; read on the edges, 8.72 / 8.78 px
    truth = ip.render(name, 0.1, 512, seed=7090, radius=8.7)
    result = segment_posts(truth.image, ip.PIXEL_UM, progress=False)
    numbers = ip.score(truth, result)
    assert result.b_um / ip.PIXEL_UM == pytest.approx(8.7, rel=0.015), result.info
    assert abs(result.info["radius_model_px"] - 8.7) > 0.2  # the model's own radius was off
    assert abs(numbers["area_error_vs_union"]) <= 0.02, numbers


GRID_SIZE = 512
GRID_DENSITIES = (0.1, 0.3, 0.45, 0.75, 1.1)
GRID_APPEARANCES = (*ip.APPEARANCES, "movie-median")


# grid cases short of the issue's target, as measured (512^2, the grid's seed), kept at the
# target as strict xfails. First measured 2026-12-17, re-run after every change of the path
# (sessions 5-10: 50, 53, 54 passed). Session 11: every disc is placed on the exact model
# before the exact rounds and again after them (exact_stage.exact_refit), 54 -> 60 passed:
# defocus 0.75, domed 1.1, gaussian-blur 1.1, halo 1.1, jpeg-8bit 0.75 and 1.1, two-blur-rim
# 1.1 pass, and one post of fluorescence-rim-halo-dome 0.45 is lost (recall of the findable
# posts 0.9917 -> 0.9896: a post showing 5 % of its edge, 1 b from a neighbour, held by one
# disc half-way, lost to every small change since session 4); defocus 1.1 passed with the
# first sweep alone (precision 0.9907). The figures below are that run's
GRID_SHORT: dict[tuple[str, float], str] = {
    ("dark-centre", 1.1): "precision 0.9826",
    ("defocus", 0.45): "recall of the findable posts 0.9870",
    ("defocus", 1.1): "precision 0.9887",
    ("erf-wide", 0.45): "recall of the findable posts 0.9808",
    ("erf-wide", 1.1): "recall of the findable posts 0.9290; precision 0.9798; "
    "RMS with a neighbour 0.792 px; corrected count -5.3%",
    ("fluorescence-rim-halo-dome", 0.45): "recall of the findable posts 0.9896",
    ("fluorescence-rim-halo-dome", 1.1): "recall of the findable posts 0.9426",
    ("movie-median", 1.1): "corrected count -4.3%",
    ("tanh-wide", 1.1): "recall of the findable posts 0.9426",
    ("two-blur-rim", 0.45): "recall of the findable posts 0.9889",
}


def _grid_cases():
    for name in GRID_APPEARANCES:
        for rho_pi_b2 in GRID_DENSITIES:
            short = GRID_SHORT.get((name, rho_pi_b2))
            marks = [pytest.mark.xfail(strict=True, reason=short)] if short else []
            yield pytest.param(name, rho_pi_b2, marks=marks, id=f"{name}-{rho_pi_b2}")


@pytest.mark.slow
@pytest.mark.parametrize(("name", "rho_pi_b2"), list(_grid_cases()))
def test_robustness_grid(name, rho_pi_b2):
    seed = 1000 + 10 * GRID_APPEARANCES.index(name) + GRID_DENSITIES.index(rho_pi_b2)
    # the area against the true union (a 512^2 picture's covered fraction scatters by ~1.5%
    # around its own density): the segmentation's error; the table prints both
    _check(_scored(name, rho_pi_b2, GRID_SIZE, seed), rho_pi_b2, "area_error_vs_union")


# The four pictures of issue 16's table, drawn fresh: other seeds and other renderer
# settings than the issue's (and than the grid's), 1024^2 (the movie median 512^2).
ISSUE_ROWS = {
    "bright-field-0.44": (
        ip.with_settings("gaussian-blur", edge_width=1.2, gradient=0.4, snr=18.0),
        0.44,
        1024,
        2101,
    ),
    "bright-field-1.11": (
        ip.with_settings("gaussian-blur", edge_width=0.9, vignetting=0.2),
        1.11,
        1024,
        2102,
    ),
    "fluorescence-rim-halo-dome-0.45": (
        ip.with_settings(
            "fluorescence-rim-halo-dome", second_width=2.2, second_weight=0.4, halo=0.1, dome=0.15
        ),
        0.45,
        1024,
        2103,
    ),
    "movie-median-0.417": (
        ip.with_settings(ip.MOVIE_POSTS, edge_width=1.0, contrast=0.13),
        0.417,
        512,
        2104,
    ),
}


# rows short of the issue's target (strict xfails with the number measured); bright-field-1.11
# (corrected count -3.1%) passes since the count's frame term: -2.8%
ROWS_SHORT: dict[str, str] = {}


@pytest.mark.slow
@pytest.mark.parametrize(
    "row",
    [
        pytest.param(row, marks=[pytest.mark.xfail(strict=True, reason=ROWS_SHORT[row])])
        if row in ROWS_SHORT
        else row
        for row in ISSUE_ROWS
    ],
)
def test_issue_rows_on_fresh_pictures(row):
    appearance, rho_pi_b2, size, seed = ISSUE_ROWS[row]
    if row.startswith("movie-median"):
        truth = ip.render_movie_median(rho_pi_b2, size, seed, n_frames=51, posts=appearance)
    else:
        truth = ip.render(appearance, rho_pi_b2, size, seed)
    result = segment_posts(truth.image, ip.PIXEL_UM, ip.B_UM, progress=False)
    numbers = ip.score(truth, result)
    _print((row, rho_pi_b2, size, seed), numbers)
    _check(numbers, rho_pi_b2, "area_error_vs_union")
