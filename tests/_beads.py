"""A small movie renderer independent of ``simulate.movie``, for tests on "foreign" movies.

Brownian beads seen in bright field (trackpy's walkthrough kind: dark spots on a bright
background) or fluorescent discs, drawn with a different image model than the project's
renderer: each particle is an Airy pattern ``(2 J1(k r) / (k r))^2`` (the diffraction
image of a point) or a top-hat disc convolved with a Gaussian, supersampled on a 3 x 3 grid
per pixel, with shot noise and 8-bit quantisation. Motion is 2-D Brownian with a uniform
drift (beads) or persistent straight runs (discs), so nothing here shares a constant with
the roller renderer.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.special import j1

SUPERSAMPLE = 3


def brownian_tracks(
    n_beads: int,
    n_frames: int,
    shape: tuple[int, int],
    *,
    diffusion_px2: float,
    drift_px: tuple[float, float] = (0.0, 0.0),
    seed: int = 0,
) -> pd.DataFrame:
    """True positions (px) of Brownian beads: ``<dx^2> = 2 D`` per frame and axis, plus a drift
    of ``drift_px`` per frame shared by all; beads start uniformly inside the field."""
    rng = np.random.default_rng(seed)
    height, width = shape
    start = rng.uniform([0, 0], [width, height], (n_beads, 2))
    steps = rng.normal(0.0, np.sqrt(2 * diffusion_px2), (n_frames - 1, n_beads, 2))
    steps += np.asarray(drift_px, dtype=float)
    path = np.concatenate([start[None], start[None] + np.cumsum(steps, axis=0)])
    frame, particle = np.meshgrid(np.arange(n_frames), np.arange(n_beads), indexing="ij")
    return pd.DataFrame(
        {
            "particle": particle.ravel(),
            "frame": frame.ravel(),
            "x": path[..., 0].ravel(),
            "y": path[..., 1].ravel(),
        }
    ).sort_values(["particle", "frame"], ignore_index=True)


def _airy(r: np.ndarray, first_zero_px: float) -> np.ndarray:
    k = 3.8317 / first_zero_px
    kr = np.maximum(k * r, 1e-9)
    return (2 * j1(kr) / kr) ** 2


def _blurred_disc(r: np.ndarray, radius_px: float, blur_px: float) -> np.ndarray:
    from scipy.special import erf

    return 0.5 * (1 - erf((r - radius_px) / (np.sqrt(2) * blur_px)))


def render(
    truth: pd.DataFrame,
    shape: tuple[int, int],
    *,
    spot: str = "airy",
    size_px: float = 4.0,
    blur_px: float = 0.8,
    background: float = 180.0,
    contrast: float = -120.0,
    photons: float = 20.0,
    seed: int = 0,
) -> np.ndarray:
    """Frames (n, height, width) uint8 of the particles in ``truth`` (px, ``frame``).

    ``spot="airy"``: an Airy pattern with its first dark ring at ``size_px``;
    ``spot="disc"``: a disc of radius ``size_px`` blurred by a Gaussian of ``blur_px``.
    ``contrast`` < 0 draws dark spots on the bright ``background``. ``photons`` per grey
    level sets the shot noise.
    """
    rng = np.random.default_rng(seed)
    height, width = shape
    n_frames = int(truth["frame"].max()) + 1
    reach = int(np.ceil(3 * size_px + 3 * blur_px)) + 1
    offsets = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
    frames = np.empty((n_frames, height, width), np.uint8)
    by_frame = truth.groupby("frame")
    for k in range(n_frames):
        image = np.full((height, width), 0.0)
        if k in by_frame.groups:
            rows = by_frame.get_group(k)
            for x, y in rows[["x", "y"]].to_numpy():
                x0, x1 = max(int(x) - reach, 0), min(int(x) + reach + 1, width)
                y0, y1 = max(int(y) - reach, 0), min(int(y) + reach + 1, height)
                if x0 >= x1 or y0 >= y1:
                    continue
                xs = np.arange(x0, x1)[None, :, None, None] + offsets[None, None, None, :]
                ys = np.arange(y0, y1)[:, None, None, None] + offsets[None, None, :, None]
                r = np.hypot(xs - x, ys - y)
                if spot == "airy":
                    profile = _airy(r, size_px)
                else:
                    profile = _blurred_disc(r, size_px, blur_px)
                image[y0:y1, x0:x1] += profile.mean(axis=(2, 3))
        mean = np.clip(background + contrast * np.minimum(image, 1.5), 0, None)
        noisy = rng.poisson(mean * photons) / photons
        frames[k] = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    return frames


def crowded_rollers(
    n_singles: int,
    n_pairs: int,
    n_frames: int,
    shape: tuple[int, int],
    *,
    diameter_px: float,
    step_px: float,
    gap_px: tuple[float, float] = (0.0, 2.0),
    rotation: float = 0.05,
    seed: int = 0,
) -> pd.DataFrame:
    """Self-propelled discs, many of them in touching pairs that travel together.

    ``n_pairs`` doublets keep a centre distance ``diameter_px + gap`` (gap drawn in
    ``gap_px``) side by side while they move; singles roll alone. Headings diffuse by
    ``rotation`` rad per frame; positions wrap around the field (periodic), so the
    density stays constant. Positions in px, one row per disc per frame.
    """
    rng = np.random.default_rng(seed)
    height, width = shape
    n_groups = n_singles + n_pairs
    centre = rng.uniform([0, 0], [width, height], (n_groups, 2))
    heading = rng.uniform(0, 2 * np.pi, n_groups)
    spacing = diameter_px + rng.uniform(*gap_px, n_pairs)
    rows = []
    label = np.arange(n_singles + 2 * n_pairs)
    for frame in range(n_frames):
        direction = np.column_stack([np.cos(heading), np.sin(heading)])
        normal = np.column_stack([-direction[:, 1], direction[:, 0]])
        singles = centre[:n_singles]
        pair_centre = centre[n_singles:]
        offset = normal[n_singles:] * (spacing[:, None] / 2)
        xy = np.concatenate([singles, pair_centre + offset, pair_centre - offset])
        xy = np.mod(xy, [width, height])
        rows.append(pd.DataFrame({"particle": label, "frame": frame, "x": xy[:, 0], "y": xy[:, 1]}))
        centre = centre + step_px * direction
        heading = heading + rng.normal(0, rotation, n_groups)
    return pd.concat(rows, ignore_index=True).sort_values(["particle", "frame"], ignore_index=True)


def recall(found: pd.DataFrame, truth: pd.DataFrame, max_distance: float = 1.5) -> float:
    """Fraction of true positions with a detection within ``max_distance`` px (one-to-one,
    per frame, Hungarian matching), away from the edges by ``margin``."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    hits = 0
    total = 0
    found_groups = dict(tuple(found.groupby("frame")))
    for frame, rows in truth.groupby("frame"):
        true_xy = rows[["x", "y"]].to_numpy()
        total += len(true_xy)
        if frame not in found_groups:
            continue
        distance = cdist(true_xy, found_groups[frame][["x", "y"]].to_numpy())
        r, c = linear_sum_assignment(np.where(distance <= max_distance, distance, 1e6))
        hits += int((distance[r, c] <= max_distance).sum())
    return hits / total
