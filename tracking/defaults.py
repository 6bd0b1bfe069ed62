"""Detection and linking defaults measured in the movie itself, not taken from one experiment.

The reference experiment (rollers 4.8 um across at 1.15 um/px, ~1 px per frame) is one
movie among many: Brownian beads at another magnification have other spot sizes and
displacements. So the defaults come from what a few frames show:

- :func:`feature_sigma` / :func:`measured_diameter`: the spot size, from the scale of the
  strongest scale-normalised Laplacian-of-Gaussian responses (Lindeberg, Int. J. Comput.
  Vision 30, 79 (1998)); trackpy's ``diameter`` is the smallest odd number >= 4 sigma,
  which on synthetic spots of three models (blurred discs, Airy patterns, the project's
  rollers) is where trackpy's centroid error is smallest;
- :func:`robust_minmass`: trackpy's ``minmass`` from the mass distribution of all local
  maxima (noise and features), never above the features it is meant to keep;
- :func:`measured_step`: the typical displacement between frames, from nearest-neighbour
  matches between consecutive frames, for the search range.

Each either returns a value or raises :class:`rollers.core.InputError` naming the flag to
set, before the heavy work.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd

from rollers.core import InputError

#: Scales searched (px), log-spaced: spots from ~3 to ~60 px across.
SIGMAS = np.geomspace(0.8, 15.0, 24)
#: Crop of each sample frame searched (px): enough spots, bounded cost on 2048^2 frames.
CROP = 384


def feature_sigma(frames: list[np.ndarray], *, invert: bool = False, n_peaks: int = 40) -> float:
    """Gaussian-equivalent size sigma (px) of the strongest spots in ``frames``.

    For each frame (its central ``CROP`` x ``CROP`` px) the scale-normalised LoG
    ``-sigma^2 lap G_sigma * I`` (bright spots positive; dark ones with ``invert``) is
    computed on :data:`SIGMAS`; its local maxima in position and scale that stand out of
    the noise peaks (response above their median + 5 MAD) are features, the
    ``n_peaks`` strongest over all frames are kept, and the median of their scales
    (refined by a parabola in log sigma) is returned. A disc of radius ``r`` blurred by
    ``b`` peaks at ``sqrt(r^2 / 2 + b^2)``, a Gaussian spot at its sigma.

    Raises
    ------
    InputError
        When no spot stands out (a blank or saturated frame), naming ``--diameter``.
    """
    from scipy import ndimage

    scales: list[float] = []
    strengths: list[float] = []
    for frame in frames:
        image = _crop(np.asarray(frame, dtype=np.float64))
        if invert:
            image = -image
        image = image - np.median(image)
        spread = np.percentile(image, 99.9) - np.percentile(image, 0.1)
        if not np.isfinite(spread) or spread <= 0:
            continue
        image /= spread
        stack = np.stack([-(s**2) * ndimage.gaussian_laplace(image, s) for s in SIGMAS])
        peak = ndimage.maximum_filter(stack, size=(3, 5, 5), mode="nearest")
        is_peak = (stack == peak) & (stack > 0)
        is_peak[[0, -1]] = False  # a maximum at the edge of the scale range is no estimate
        k, y, x = np.nonzero(is_peak)
        if len(k) == 0:
            continue
        response = stack[k, y, x]
        # Features are the outliers among the peaks; most peaks are noise.
        centre = np.median(response)
        spread = 1.4826 * np.median(np.abs(response - centre))
        standing = np.flatnonzero(response > centre + 5 * spread)
        order = standing[np.argsort(-response[standing])][:n_peaks]
        for i in order:
            scales.append(_refine(stack[:, y[i], x[i]], int(k[i])))
            strengths.append(float(response[i]))
    if not scales:
        raise InputError(
            "no spot stands out in the sample frames (blank, flat or saturated?); "
            "give the feature size with --diameter PX"
        )
    best = np.argsort(-np.asarray(strengths))[:n_peaks]
    return float(np.median(np.asarray(scales)[best]))


def measured_diameter(sigma: float) -> int:
    """trackpy's ``diameter`` for spots of Gaussian-equivalent size ``sigma``: the smallest
    odd integer >= ``4 sigma`` (at least 3)."""
    value = max(3, math.ceil(4.0 * float(sigma) - 1e-9))
    return value if value % 2 else value + 1


def robust_minmass(mass: np.ndarray, noise_sigmas: float = 5.0) -> tuple[float, str]:
    """minmass from the masses of all local maxima (``minmass=0``) on a few frames.

    The noise maxima form a bell at low mass; real features sit above it. The cut is
    ``median + noise_sigmas * sigma`` of the noise bell, with ``sigma`` from its lower
    half (``median - q16``), which the bright features do not reach
    (:func:`tracking.detect.suggest_minmass` takes the full width and so moves up with the
    features when they are many). When that cut would still drop more than half of the
    brighter class, it falls to the valley between the classes (Otsu's threshold on log
    mass, when the classes are well apart). A cut that leaves fewer than 1 in 1000
    maxima standing is an error naming ``--minmass``.

    Returns
    -------
    minmass : float
    how : str
        Which rule set it (recorded in the table's params).
    """
    mass = np.asarray(mass, dtype=np.float64)
    mass = mass[np.isfinite(mass) & (mass > 0)]
    if len(mass) < 10:
        return 0.0, "too few maxima to estimate: 0"
    q16, q50 = np.percentile(mass, [16, 50])
    cut = q50 + noise_sigmas * (q50 - q16)
    how = f"median + {noise_sigmas:g} sigma of the noise maxima"
    kept = int((mass > cut).sum())
    valley = _otsu_log(mass)
    if valley is not None and valley < cut and kept < 0.5 * (mass > valley).sum():
        # The sigma rule eats into the features' class (features are many, or the noise
        # bell is wide): fall back to the valley when the classes are well apart.
        lower = np.log(mass[mass <= valley])
        upper = np.log(mass[mass > valley])
        if np.median(upper) - np.median(lower) > 3 * np.std(lower):
            cut, how = valley, "valley between noise and features (Otsu, log mass)"
            kept = int((mass > cut).sum())
    if kept == 0 or kept < 1e-3 * len(mass):
        raise InputError(
            f"minmass 'auto' would keep {kept} of {len(mass)} local maxima (cut {cut:.4g}, "
            f"largest mass {mass.max():.4g}): no feature stands above the noise; give "
            "--minmass (see --preview), or check --invert and --diameter"
        )
    return float(cut), how


def measured_step(features: pd.DataFrame) -> tuple[float, float]:
    """Typical displacement between consecutive frames (px) and the spacing of features.

    Each feature of frame ``k`` is matched to its nearest neighbour in frame ``k + 1``;
    a match counts when it is mutual and shorter than 0.3 times the distance to the
    second-nearest candidate (Lowe's ratio test: unambiguous, not aliased). Returns the 95th
    percentile of the counted displacements and the median nearest-neighbour spacing.

    Raises
    ------
    InputError
        When too few matches are unambiguous (displacements comparable to the spacing),
        naming ``--search-range``.
    """
    from scipy.spatial import cKDTree

    steps: list[np.ndarray] = []
    spacing: list[np.ndarray] = []
    frames = sorted(features["frame"].unique())
    groups = {f: g[["x", "y"]].to_numpy() for f, g in features.groupby("frame")}
    n_candidates = 0
    for a, b in itertools.pairwise(frames):
        if b != a + 1 or len(groups[a]) < 1 or len(groups[b]) < 1:
            continue
        here, there = groups[a], groups[b]
        own = cKDTree(here).query(here, k=2)[0][:, 1]  # inf for a lone feature
        distance, index = cKDTree(there).query(here, k=2)  # inf for a lone candidate
        forward, j = distance[:, 0], index[:, 0]
        _, back = cKDTree(here).query(there)
        mutual = back[j] == np.arange(len(here))
        # Lowe's ratio test: the partner must be much nearer than the next candidate,
        # or the match may be aliased (displacements near half the spacing).
        clear = mutual & (forward < 0.3 * distance[:, 1])
        n_candidates += len(here)
        steps.append(forward[clear])
        spacing.append(own)
    if not steps:
        raise InputError(
            "no two consecutive frames with features to measure the displacement; "
            "give --search-range PX"
        )
    counted = np.concatenate(steps)
    if len(counted) < max(3, 0.3 * n_candidates):
        raise InputError(
            f"only {len(counted)} of {n_candidates} features have an unambiguous partner in "
            "the next frame (displacements comparable to their spacing): give the search "
            "range with --search-range PX (or --v0 UM_S for rollers)"
        )
    spacings = np.concatenate(spacing)
    spacings = spacings[np.isfinite(spacings)]
    typical = float(np.median(spacings)) if len(spacings) else math.nan
    return float(np.percentile(counted, 95)), typical


def search_range_from_step(step_px: float, memory: int) -> float:
    """Search range (px) for a measured 95th-percentile step: room for the step over a
    gap of ``memory`` frames (linear growth up to 3 frames, as
    :func:`tracking.link.default_search_range`), plus 1 px."""
    return float(min(int(memory) + 1, 3) * step_px + 1.0)


def _crop(image: np.ndarray) -> np.ndarray:
    height, width = image.shape[:2]
    y0 = max(0, (height - CROP) // 2)
    x0 = max(0, (width - CROP) // 2)
    return image[y0 : y0 + CROP, x0 : x0 + CROP]


def _refine(profile: np.ndarray, k: int) -> float:
    """Scale of the maximum of ``profile`` near index ``k``, parabola in log sigma."""
    logs = np.log(SIGMAS)
    left, centre, right = profile[k - 1], profile[k], profile[k + 1]
    denominator = left - 2 * centre + right
    shift = 0.5 * (left - right) / denominator if denominator < 0 else 0.0
    step = logs[1] - logs[0]
    return float(math.exp(logs[k] + float(np.clip(shift, -0.5, 0.5)) * step))


def _otsu_log(mass: np.ndarray) -> float | None:
    from skimage.filters import threshold_otsu

    logs = np.log(mass)
    if np.ptp(logs) <= 0:
        return None
    return float(math.exp(threshold_otsu(logs)))


# --------------------------------------------------------------------------- resolution


def sample_positions(n_frames: int, n_sample: int) -> list[int]:
    """``n_sample`` frame positions spread evenly over a movie of ``n_frames``."""
    return [int(k) for k in np.unique(np.linspace(0, n_frames - 1, n_sample).round())]


def check_roller_size(
    roller_diameter_um: float,
    pixel_size_um: float,
    sigma: float,
    frame_shape: tuple[int, int] | None = None,
) -> None:
    """A roller diameter and pixel size that contradict the spots seen are an error.

    The rollers must span at least a pixel, and the measured spot (diameter ~ 2.4 sigma
    for a blurred disc) must be within a factor 4 of ``roller_diameter_um / pixel_size_um``:
    e.g. a pixel size typed in nm (1150 for 1.15 um/px) gives rollers of 0.004 px.
    """
    roller_px = roller_diameter_um / pixel_size_um
    if frame_shape is not None and roller_px >= min(frame_shape):
        raise InputError(
            f"roller diameter {roller_diameter_um:g} um = {roller_px:.4g} px at "
            f"{pixel_size_um:g} um/px does not fit in the frames ({frame_shape[1]} x "
            f"{frame_shape[0]} px); check --roller-diameter (um) and --pixel-size (um per px)"
        )
    spot_px = 2.4 * sigma
    if roller_px < 1.0 or not 0.25 <= roller_px / spot_px <= 4.0:
        raise InputError(
            f"rollers of {roller_diameter_um:g} um at {pixel_size_um:g} um/px would be "
            f"{roller_px:.3g} px across, but the spots in the movie are about {spot_px:.2g} px: "
            "check --pixel-size (in um per px) and --roller-diameter (um), or give "
            "--diameter PX"
        )


def default_separation(sigma: float, roller_px: float | None) -> float:
    """Minimum separation (px) of two features: close enough for touching rollers.

    trackpy's default, ``diameter + 1``, merges two rollers closer than about two roller
    diameters (the dimmer is dropped). Two spots are resolvable down to about 2.5 sigma
    apart (their FWHM, 2.35 sigma); rollers cannot be closer than their diameter.
    """
    separation = max(3.0, 2.5 * sigma)
    if roller_px is not None:
        separation = max(separation, float(roller_px))
    return float(separation)
