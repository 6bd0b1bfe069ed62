"""What a segmentation returns: the posts found and the densities they give."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rollers.lattice.core import Lattice
from rollers.lattice.segmentation import hidden as hidden_posts

DEFAULT_INTERACTION_FACTOR = 2.0  # l ~ 2b (docs/design.md section 2)


@dataclass(frozen=True)
class Segmentation:
    """Posts found in a picture, and the densities they give.

    Attributes
    ----------
    lattice : Lattice
        Centres in um of the posts whose centre lies in the picture, ``b`` in um, the
        picture's ``window``, ``length_unit="um"``, ``edge`` True for posts cut by the border.
    rho : float
        Number density of centres, per um^2 (count / window area).
    rho_pi_b2 : float
        ``rho pi b^2`` from the count.
    covered_fraction : float
        Fraction of the picture covered by posts: of the pixels whose coverage is above the
        level that a single post of this picture shows at its radius ``b`` (read on the
        picture's lone edges, :func:`~.area.measured_edge_level`; ~0.5 for a blurred disc),
        less the excess that blur gives such a level set where posts overlap, measured on
        the model of the found discs (:func:`~.area.threshold_bias`), and less the pixels
        that noise carries across the level (:func:`~.area.noise_crossing_bias`; the
        fraction before both is ``lattice.meta["covered_fraction_thresholded"]``). The
        level set of a post is then its disc, whatever its interior (domed, dark-centred)
        or its halo.
    rho_pi_b2_covered : float
        ``-ln(1 - covered_fraction)``: the second estimate of ``rho pi b^2``, exact on
        average for Poisson posts (paper: posts placed uniformly at random).
    b_um, b_spread_um : float
        Post radius used (given or fitted) and the spread (std) of per-post radii.
    b_estimated : bool
        True when ``b`` was fitted.
    edge_width_px : float
        Fitted width ``s`` of the blurred edge (PSF and pixel together).
    centers_px : ndarray (n, 2)
        Centres in pixels of every fitted post, including those centred just outside.
    inside : ndarray of bool (n,)
        Which ``centers_px`` lie inside the picture (they make ``lattice``).
    coverage : ndarray (H, W)
        The flattened, normalised picture (0 free space, 1 post).
    polarity : {"dark", "bright"}
        Posts darker or brighter than the background.
    pixel_size_um : float
    info : dict
        Fit diagnostics: residual rms, rounds, number of seeds, added and removed discs.
    rho_pi_b2_corrected : float
        ``rho pi b^2`` from the count corrected for the posts no picture shows: the
        solution of ``phi = phi_showing / (1 - h(phi) - k(phi) F)``, ``phi_showing`` the
        density of the found posts showing at least ``COUNT_VISIBLE_EDGE`` (6 %) of their
        circumference outside every other found post (``lattice.meta
        ["rho_pi_b2_count_showing"]``), ``h`` the expected fraction of Poisson posts that
        do not (they show under 3 % outside every other post, or under 6 % outside the
        others that do), ``k(phi) F`` that of posts whose exposed edge lies beyond the
        picture's border (``F = R 2 (W + H) / (W H)``; seeded Monte Carlo tables,
        :mod:`lattice.segmentation.hidden`, which states the assumptions). ``rho_pi_b2``
        stays the raw count of every post found.
    hidden_fraction : float
        ``h + k F`` at the corrected density: the fraction of posts assumed not counted.
    densities_agree : bool
        Whether the corrected count and ``-ln(1 - covered)`` agree within twice their
        combined error (:func:`density_check`).
    density_check : str
        That check in words, with the numbers and which estimate to trust.
    """

    lattice: Lattice
    rho: float
    rho_pi_b2: float
    covered_fraction: float
    rho_pi_b2_covered: float
    b_um: float
    b_spread_um: float
    b_estimated: bool
    edge_width_px: float
    centers_px: np.ndarray
    inside: np.ndarray
    coverage: np.ndarray
    polarity: str
    pixel_size_um: float
    info: dict[str, Any] = field(default_factory=dict)
    rho_pi_b2_corrected: float = math.nan
    hidden_fraction: float = math.nan
    densities_agree: bool = True
    density_check: str = ""

    def summary(self) -> dict[str, Any]:
        """The numbers to print: count, radius, and both density estimates side by side."""
        return {
            "n_posts": self.lattice.n,
            "n_edge": int(self.lattice.edge.sum()) if self.lattice.edge is not None else 0,
            "b_um": self.b_um,
            "b_spread_um": self.b_spread_um,
            "b_estimated": self.b_estimated,
            "rho_per_um2": self.rho,
            "rho_pi_b2_count": self.rho_pi_b2,
            "rho_pi_b2_count_corrected": self.rho_pi_b2_corrected,
            "hidden_fraction": self.hidden_fraction,
            "covered_fraction": self.covered_fraction,
            "rho_pi_b2_covered": self.rho_pi_b2_covered,
            "polarity": self.polarity,
            "densities_agree": self.densities_agree,
            "density_check": self.density_check,
        }


def build_result(
    fit, coverage, polarity, pixel_size_um, estimated, interaction_range_um, keep_outside
) -> Segmentation:
    height, width = coverage.shape
    centres = fit["centres"]
    radius = float(fit["radius"])
    inside = (
        (centres[:, 0] >= -0.5)
        & (centres[:, 0] < width - 0.5)
        & (centres[:, 1] >= -0.5)
        & (centres[:, 1] < height - 0.5)
    )
    edge = (
        (centres[:, 0] - radius < -0.5)
        | (centres[:, 0] + radius > width - 0.5)
        | (centres[:, 1] - radius < -0.5)
        | (centres[:, 1] + radius > height - 0.5)
    )
    b_um = radius * pixel_size_um
    spread = _radius_spread(fit, radius) * pixel_size_um
    window = window_um(coverage.shape, pixel_size_um)
    area = (window[1] - window[0]) * (window[3] - window[2])
    rho = float(inside.sum()) / area
    thresholded = float(np.mean(coverage > fit.get("edge_level", 0.5)))
    blur_bias = float(fit.get("info", {}).get("covered_blur_bias", 0.0))
    noise_bias = float(fit.get("info", {}).get("covered_noise_bias", 0.0))
    covered = min(max(thresholded - blur_bias - noise_bias, 0.0), 1.0)
    keep = np.ones(len(centres), bool) if keep_outside else inside
    rho_pi_b2 = rho * math.pi * b_um**2
    # counted: the discs that show COUNT_VISIBLE_EDGE of their edge among those kept; the
    # others, found or not, are the Poisson share h (hidden.py); the picture's border hides
    # posts too (their edge shown beyond it): k(phi) R P / A
    counted = inside & (
        hidden_posts.visible_edge_fractions(centres, radius) >= hidden_posts.COUNT_VISIBLE_EDGE
    )
    rho_pi_b2_counted = float(counted.sum()) / area * math.pi * b_um**2
    frame = hidden_posts.frame_ratio(coverage.shape, radius)
    corrected, hidden = hidden_posts.corrected_rho_pi_b2(rho_pi_b2_counted, frame)
    agree, statement = density_check(corrected, _minus_log_free(covered), int(inside.sum()), hidden)
    meta = {
        "source": "segment_posts",
        "pixel_size_um": pixel_size_um,
        "b_estimated": estimated,
        "b_spread_um": spread,
        "edge_width_px": fit["s"],
        "polarity": polarity,
        "covered_fraction": covered,
        "covered_fraction_thresholded": thresholded,
        "rho_pi_b2_covered": _minus_log_free(covered),
        "rho_pi_b2_count_corrected": corrected,
        "rho_pi_b2_count_showing": rho_pi_b2_counted,
        "n_showing": int(counted.sum()),
        "hidden_fraction": hidden,
        "frame_ratio": frame,
        "inside": inside[keep].tolist() if keep_outside else None,
        **{k: v for k, v in fit["info"].items()},
    }
    lattice = Lattice(
        centers=centres[keep] * pixel_size_um,
        l=interaction_range_um or DEFAULT_INTERACTION_FACTOR * b_um,
        b=b_um,
        window=window,
        length_unit="um",
        edge=edge[keep],
        meta=meta,
    )
    return Segmentation(
        lattice=lattice,
        rho=rho,
        rho_pi_b2=rho_pi_b2,
        covered_fraction=covered,
        rho_pi_b2_covered=_minus_log_free(covered),
        b_um=b_um,
        b_spread_um=spread,
        b_estimated=estimated,
        edge_width_px=float(fit["s"]),
        centers_px=centres,
        inside=inside,
        coverage=coverage,
        polarity=polarity,
        pixel_size_um=pixel_size_um,
        info=fit["info"],
        rho_pi_b2_corrected=corrected,
        hidden_fraction=hidden,
        densities_agree=agree,
        density_check=statement,
    )


def density_check(
    corrected: float, covered: float, n_posts: int, hidden: float
) -> tuple[bool, str]:
    """Do the count-based and the area-based densities agree? ``(agree, statement)``.

    Both estimate ``rho pi b^2`` of the same picture. Their difference scatters, for Poisson
    posts, by ``c(phi) / sqrt(n)`` relative with ``c = 0.2 + 0.4 phi`` (seeded Monte Carlo,
    40 pictures of 512^2 px per density at phi = 0.1-1.6: c = 0.19, 0.25, 0.27, 0.41, 0.67,
    0.61); the hidden-post correction adds a quarter of itself, the flattening 1% of the
    area estimate. They disagree when they differ by more than twice that combined error.
    Then the area estimate is the one to trust: a second disc inside one post, or a post
    no segmentation sees, changes the count and not the covered area.
    """
    if n_posts == 0 or not (math.isfinite(corrected) and math.isfinite(covered)):
        return True, ""
    phi = max(covered, 1e-9)
    relative = math.hypot(
        (0.2 + 0.4 * phi) / math.sqrt(n_posts),
        0.25 * hidden / max(1.0 - hidden, 1e-9),
        0.01,
    )
    combined = 2.0 * relative * phi
    difference = corrected - covered
    if abs(difference) <= combined:
        return True, (
            f"count and area agree: {corrected:.3f} vs {covered:.3f} "
            f"(difference {difference:+.3f}, within their combined error {combined:.3f})"
        )
    cause = "posts split in two" if difference > 0 else "posts missed"
    return False, (
        f"count and area DISAGREE: {corrected:.3f} (corrected count) vs {covered:.3f} "
        f"(-ln(1 - covered)), difference {difference:+.3f}, more than their combined error "
        f"{combined:.3f}; trust the area estimate (the count suggests {cause}; check the "
        "overlay)"
    )


def _radius_spread(fit, radius) -> float:
    """Weighted std of per-post radii (one Gauss-Newton step each, others fixed).

    Only posts with at least a third of a full edge visible weigh in: the radius of a
    sliver is not measured.
    """
    steps, weights = fit["radius_steps"], fit["radius_weights"]
    good = np.isfinite(steps) & (weights > 0)
    if good.sum() < 2:
        return math.nan
    full = np.max(weights[good])
    good &= weights > full / 3
    if good.sum() < 2:
        return math.nan
    w = weights[good]
    mean = np.average(steps[good], weights=w)
    return float(math.sqrt(np.average((steps[good] - mean) ** 2, weights=w)))


def _minus_log_free(covered: float) -> float:
    return math.inf if covered >= 1.0 else -math.log1p(-covered)


def window_um(shape, pixel_size_um) -> tuple[float, float, float, float]:
    height, width = shape
    p = pixel_size_um
    return (-0.5 * p, (width - 0.5) * p, -0.5 * p, (height - 0.5) * p)


def empty_result(
    image, pixel_size_um, post_radius_um, interaction_range_um, coverage=None, reason=""
):
    """No posts: an empty lattice, rho = 0; ``info["empty_reason"]`` says why."""
    b_um = post_radius_um
    l_um = interaction_range_um or DEFAULT_INTERACTION_FACTOR * (b_um or 10.0)
    lattice = Lattice(
        centers=np.zeros((0, 2)),
        l=l_um,
        b=b_um,
        window=window_um(image.shape, pixel_size_um),
        length_unit="um",
        edge=np.zeros(0, bool),
        meta={"source": "segment_posts", "pixel_size_um": pixel_size_um, "empty": True},
    )
    return Segmentation(
        lattice=lattice,
        rho=0.0,
        rho_pi_b2=0.0,
        covered_fraction=0.0,
        rho_pi_b2_covered=0.0,
        b_um=math.nan if b_um is None else float(b_um),
        b_spread_um=math.nan,
        b_estimated=False,
        edge_width_px=math.nan,
        centers_px=np.zeros((0, 2)),
        inside=np.zeros(0, bool),
        coverage=np.zeros(image.shape) if coverage is None else coverage,
        polarity="none",
        pixel_size_um=pixel_size_um,
        info={"empty": True, "empty_reason": reason},
        rho_pi_b2_corrected=0.0,
        hidden_fraction=0.0,
    )
