"""Scores of detection and linking against a known truth (synthetic movies).

Used by the tests and the benchmark; handy for anyone checking parameters on a movie
rendered by :func:`simulate.movie.render_movie`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.special import erfc


@dataclass(frozen=True)
class DetectionScore:
    """Recall, precision and position error of detected features against the truth."""

    recall: float
    precision: float
    rms_error_px: float
    rms_distance_px: float
    n_truth: int
    n_found: int
    n_matched: int

    def as_dict(self) -> dict:
        return asdict(self)


def match_frame(found_xy: np.ndarray, truth_xy: np.ndarray, max_distance: float):
    """One-to-one matching within ``max_distance`` minimising the total distance.

    Returns ``(found_index, truth_index, distance)`` arrays (Hungarian assignment on the
    pairs closer than ``max_distance``, found with a KD-tree).
    """
    empty = (np.empty(0, int), np.empty(0, int), np.empty(0))
    if len(found_xy) == 0 or len(truth_xy) == 0:
        return empty
    pairs = cKDTree(found_xy).sparse_distance_matrix(
        cKDTree(truth_xy), max_distance, output_type="coo_matrix"
    )
    if pairs.nnz == 0:
        return empty
    rows, row_codes = np.unique(pairs.row, return_inverse=True)
    cols, col_codes = np.unique(pairs.col, return_inverse=True)
    cost = np.full((len(rows), len(cols)), 1e6)
    cost[row_codes, col_codes] = pairs.data
    r, c = linear_sum_assignment(cost)
    ok = cost[r, c] <= max_distance
    return rows[r[ok]], cols[c[ok]], cost[r[ok], c[ok]]


def interior(
    frame: pd.DataFrame, shape: tuple[int, int], margin_px: float, x: str = "x", y: str = "y"
) -> np.ndarray:
    """Rows whose position is at least ``margin_px`` from every image edge (pixel centres
    at integer coordinates)."""
    height, width = shape
    xs = frame[x].to_numpy()
    ys = frame[y].to_numpy()
    return (
        (xs >= margin_px)
        & (xs <= width - 1 - margin_px)
        & (ys >= margin_px)
        & (ys <= height - 1 - margin_px)
    )


def detection_score(
    found: pd.DataFrame,
    truth: pd.DataFrame,
    shape: tuple[int, int],
    *,
    max_distance: float = 1.0,
    margin_px: float = 4.0,
    found_xy: tuple[str, str] = ("x", "y"),
    resolvable_px: float | None = None,
) -> DetectionScore:
    """Score features (px, trackpy columns) against the truth table of a synthetic movie.

    Only the interior (``margin_px`` from the edges, where trackpy cannot look) counts:
    recall = matched interior truths / interior truths, precision = matched interior
    features / interior features, RMS error over matched pairs; matches are one-to-one
    within ``max_distance`` px in each frame. ``rms_error_px`` is the RMS error per
    coordinate, ``sqrt(<dx^2 + dy^2> / 2)`` (the usual localisation precision);
    ``rms_distance_px`` is the RMS 2-D distance, ``sqrt(2)`` times larger.

    With ``resolvable_px`` (e.g. trackpy's ``separation``, the closest two features can
    be), only resolvable rollers count: a true roller with another closer than
    ``resolvable_px`` in the same frame is left out of the recall and the RMS, and so is
    every feature within ``resolvable_px`` of such a roller from the precision. The
    simulated rollers are points that may overlap (paper eq. 1 has no roller-roller
    interaction), which real rollers never do; no detector can resolve two overlapping
    discs, and trackpy by design reports one feature for two closer than ``separation``.
    """
    fx, fy = found_xy
    if resolvable_px is not None:
        # Crowding is judged on the whole field: a neighbour may be outside the interior.
        crowded = crowded_rows(truth, resolvable_px)
        found = found.loc[~near_rows(found, truth.loc[crowded], resolvable_px, fx, fy)]
        truth = truth.loc[~crowded]
    found = found.loc[interior(found, shape, margin_px, fx, fy)]
    truth = truth.loc[interior(truth, shape, margin_px)]
    squared = []
    n_matched = 0
    found_groups = dict(tuple(found.groupby("frame")))
    for frame_no, truth_frame in truth.groupby("frame"):
        found_frame = found_groups.get(frame_no)
        if found_frame is None:
            continue
        _, _, distance = match_frame(
            found_frame[[fx, fy]].to_numpy(), truth_frame[["x", "y"]].to_numpy(), max_distance
        )
        n_matched += len(distance)
        squared.append(distance**2)
    errors = np.concatenate(squared) if squared else np.empty(0)
    return DetectionScore(
        recall=n_matched / max(len(truth), 1),
        precision=n_matched / max(len(found), 1),
        rms_error_px=float(np.sqrt(errors.mean() / 2)) if len(errors) else float("nan"),
        rms_distance_px=float(np.sqrt(errors.mean())) if len(errors) else float("nan"),
        n_truth=len(truth),
        n_found=len(found),
        n_matched=n_matched,
    )


def crowded_rows(truth: pd.DataFrame, distance_px: float) -> np.ndarray:
    """Rows of ``truth`` with another row of the same frame closer than ``distance_px``."""
    crowded = np.zeros(len(truth), bool)
    for rows in truth.groupby("frame").indices.values():
        if len(rows) < 2:
            continue
        xy = truth[["x", "y"]].to_numpy()[rows]
        nearest, _ = cKDTree(xy).query(xy, k=2)
        crowded[rows] = nearest[:, 1] < distance_px
    return crowded


def near_rows(
    found: pd.DataFrame, truth: pd.DataFrame, distance_px: float, x: str = "x", y: str = "y"
) -> np.ndarray:
    """Rows of ``found`` within ``distance_px`` of a ``truth`` row of the same frame."""
    near = np.zeros(len(found), bool)
    truth_groups = truth.groupby("frame").indices
    for frame_no, rows in found.groupby("frame").indices.items():
        others = truth_groups.get(frame_no)
        if others is None:
            continue
        tree = cKDTree(truth[["x", "y"]].to_numpy()[others])
        distance, _ = tree.query(found[[x, y]].to_numpy()[rows], k=1)
        near[rows] = distance < distance_px
    return near


def trajectory_recovery(
    tracks: pd.DataFrame,
    truth: pd.DataFrame,
    shape: tuple[int, int],
    *,
    max_distance: float = 1.0,
    margin_px: float = 4.0,
    min_length: int = 10,
    coverage: float = 0.95,
    resolvable_px: float | None = None,
) -> dict:
    """Fraction of true trajectories recovered as one track over their time in the field.

    Each true trajectory is cut to its stays in the interior (``margin_px`` from the
    edges); stays of at least ``min_length`` frames count. A stay is recovered when a
    single track label is matched (within ``max_distance`` px, one-to-one per frame) to it
    in at least ``coverage`` of its frames. ``tracks`` needs ``particle``, ``frame``,
    ``x``, ``y`` in px (the table of :func:`tracking.track_movie`). With ``resolvable_px``,
    stays during which the roller comes closer than ``resolvable_px`` to another are not
    counted (two overlapping discs part with ambiguous identities; see
    :func:`detection_score`).
    """
    crowded = (
        crowded_rows(truth, resolvable_px) if resolvable_px is not None else np.zeros(len(truth))
    )
    inside = interior(truth, shape, margin_px)
    truth = truth.assign(crowded=crowded.astype(bool)).loc[inside]
    truth = truth.sort_values(["particle", "frame"])
    stay = ((truth["particle"].diff() != 0) | (truth["frame"].diff() != 1)).cumsum()
    truth = truth.assign(stay=stay.to_numpy())
    label = np.full(len(truth), -1, np.int64)
    xy = _pixels(tracks)
    tracks = pd.DataFrame(
        {"particle": tracks["particle"], "frame": tracks["frame"], "x": xy[:, 0], "y": xy[:, 1]}
    )
    track_groups = dict(tuple(tracks.groupby("frame")))
    positions = {f: i for f, i in truth.groupby("frame").indices.items()}
    for frame_no, rows in positions.items():
        track_frame = track_groups.get(frame_no)
        if track_frame is None:
            continue
        fi, ti, _ = match_frame(
            track_frame[["x", "y"]].to_numpy(),
            truth.iloc[rows][["x", "y"]].to_numpy(),
            max_distance,
        )
        label[rows[ti]] = track_frame["particle"].to_numpy()[fi]
    truth = truth.assign(label=label)
    crowded_stays = truth.loc[truth["crowded"], "stay"].unique()
    truth = truth.loc[~truth["stay"].isin(crowded_stays)]
    recovered = 0
    counted = 0
    for _, rows in truth.groupby("stay"):
        if len(rows) < min_length:
            continue
        counted += 1
        labels = rows["label"].to_numpy()
        labels = labels[labels >= 0]
        if len(labels) and np.bincount(labels).max() >= coverage * len(rows):
            recovered += 1
    return {
        "recovered": recovered,
        "n_trajectories": counted,
        "fraction": recovered / max(counted, 1),
    }


def disc_localization_bound(
    snr: float,
    *,
    radius_px: float = 2.4 / 1.15,
    edge_sigma_px: float = 0.6,
    background_e: float = 100.0,
    read_noise_e: float = 5.0,
    brightness_spread: float = 0.15,
    half_width: int = 6,
) -> float:
    """Cramer-Rao bound on the position error of one blurred disc, px per coordinate.

    The disc is the image of a uniformly fluorescent sphere,
    ``S erfc((r - R) / (sqrt(2) s)) / 2`` on a background of ``B`` photo-electrons a
    pixel, recorded with Poisson shot noise plus Gaussian read noise ``sigma_r``; the SNR
    is the one of :func:`simulate.movie.render_movie`, ``S / sqrt(B + sigma_r^2)``. The
    Fisher information of the centre is ``sum_pixels (d mu / d x)^2 / (mu + sigma_r^2)``
    (Gaussian approximation of the pixel noise) with the amplitude, background, radius and
    edge width as nuisance parameters; the bound is the centre's entry of the inverse,
    averaged over the sub-pixel phase and over the rollers' brightness factors (log-normal
    of width ``brightness_spread``, median 1, as rendered). No unbiased estimator does
    better on average; the 2-D RMS distance bound is ``sqrt(2)`` times the value returned.
    """
    peak_e = float(snr) * np.sqrt(background_e + read_noise_e**2)
    offsets = np.arange(-half_width, half_width + 1, dtype=np.float64)
    xs, ys = np.meshgrid(offsets, offsets)
    nodes, weights = np.polynomial.hermite_e.hermegauss(7)
    weights = weights / weights.sum()
    variance = 0.0
    for node, weight in zip(nodes, weights, strict=True):
        amplitude = peak_e * np.exp(brightness_spread * node)
        for phase in np.linspace(0.0, 0.5, 6):
            variance += (
                weight
                * _center_variance(
                    xs, ys, phase, amplitude, background_e, radius_px, edge_sigma_px, read_noise_e
                )
                / 6
            )
    return float(np.sqrt(variance))


def _center_variance(xs, ys, phase, amplitude, background_e, radius_px, edge_px, read_noise_e):
    """Inverse Fisher information of the x centre of one disc, all six parameters free."""
    params = np.array([phase, 0.0, amplitude, background_e, radius_px, edge_px])
    mean = _disc(xs, ys, params)
    steps = np.array([1e-5, 1e-5, 1e-3, 1e-3, 1e-5, 1e-5])
    derivatives = []
    for k, step in enumerate(steps):
        shift = np.zeros_like(params)
        shift[k] = step
        difference = _disc(xs, ys, params + shift) - _disc(xs, ys, params - shift)
        derivatives.append((difference / (2 * step)).ravel())
    jac = np.array(derivatives)
    fisher = (jac / (mean.ravel() + read_noise_e**2)) @ jac.T
    return np.linalg.inv(fisher)[0, 0]


def _disc(xs, ys, params):
    x0, y0, amplitude, background, radius, edge = params
    r = np.hypot(xs - x0, ys - y0)
    return background + amplitude * 0.5 * erfc((r - radius) / (np.sqrt(2.0) * edge))


def _pixels(tracks: pd.DataFrame) -> np.ndarray:
    """Positions in px: a trajectory table converted back when it is in um."""
    if tracks.attrs.get("length_unit") == "um" and tracks.attrs.get("pixel_size"):
        return tracks[["x", "y"]].to_numpy() / float(tracks.attrs["pixel_size"])
    return tracks[["x", "y"]].to_numpy()
