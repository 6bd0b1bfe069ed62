"""Segmentation scored against a known truth (synthetic post pictures).

Used by the tests, the segmentation benchmark and the diagnostic scripts; handy for anyone
checking the segmentation on pictures rendered by
:func:`rollers.simulate.post_image.render_post_image` (or any picture whose posts are
known). The truth is read duck-typed (``centers_px``, ``inside``, ``radius_px``,
``image``, ``covered_fraction``: a :class:`rollers.simulate.post_image.PostImage`), so this
module imports nothing of :mod:`rollers.simulate`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial import cKDTree


def match_posts(truth: np.ndarray, found: np.ndarray, cutoff: float) -> np.ndarray:
    """One-to-one pairs (truth index, found index) closer than ``cutoff``, nearest first."""
    if len(truth) == 0 or len(found) == 0:
        return np.zeros((0, 2), dtype=int)
    table = cKDTree(truth).sparse_distance_matrix(cKDTree(found), cutoff, output_type="ndarray")
    used_truth, used_found, pairs = set(), set(), []
    for k in np.argsort(table["v"], kind="stable"):
        i, j = int(table["i"][k]), int(table["j"][k])
        if i not in used_truth and j not in used_found:
            used_truth.add(i)
            used_found.add(j)
            pairs.append((i, j))
    return np.array(pairs, dtype=int).reshape(-1, 2)


def segmentation_score(picture: Any, segmentation: Any) -> dict[str, Any]:
    """Recall, precision, centre errors (isolated / overlapping) and densities vs truth.

    Posts are matched one to one within half a radius (:func:`match_posts`); recall and
    precision count posts whose centre is inside the picture; "isolated" posts have no
    neighbour within ``2 b + 2`` px and clear the border, "overlapping" ones a neighbour
    closer than ``2 b``. Lengths in px, except ``b_um``.
    """
    radius = picture.radius_px
    truth_all, found_all = picture.centers_px, segmentation.centers_px
    truth_in = np.flatnonzero(picture.inside)
    found_in = np.flatnonzero(segmentation.inside)
    pairs = match_posts(truth_all, found_all, 0.5 * radius)
    matched_truth = set(pairs[:, 0].tolist())
    matched_found = set(pairs[:, 1].tolist())
    recall = np.mean([i in matched_truth for i in truth_in]) if len(truth_in) else 1.0
    precision = np.mean([j in matched_found for j in found_in]) if len(found_in) else 1.0
    errors = found_all[pairs[:, 1]] - truth_all[pairs[:, 0]]
    nearest = cKDTree(truth_all).query(truth_all, k=2)[0][:, 1] if len(truth_all) > 1 else [np.inf]
    height, width = picture.image.shape
    x, y = truth_all[:, 0], truth_all[:, 1]
    clear_of_border = (
        (x - radius > 2) & (x + radius < width - 3) & (y - radius > 2) & (y + radius < height - 3)
    )
    isolated = (np.asarray(nearest) > 2 * radius + 2) & clear_of_border
    overlapping = np.asarray(nearest) < 2 * radius
    is_iso = isolated[pairs[:, 0]]
    is_overlap = overlapping[pairs[:, 0]]
    area = height * width
    return {
        "n_true": len(truth_in),
        "n_found": len(found_in),
        "n_matched_true": int(sum(i in matched_truth for i in truth_in)),
        "n_matched_found": int(sum(j in matched_found for j in found_in)),
        "n_isolated": int(is_iso.sum()),
        "n_overlapping": int(is_overlap.sum()),
        "recall": float(recall),
        "precision": float(precision),
        "rms_isolated": float(np.sqrt(np.mean(np.sum(errors[is_iso] ** 2, 1))))
        if is_iso.any()
        else math.nan,
        "rms_overlapping": float(np.sqrt(np.mean(np.sum(errors[is_overlap] ** 2, 1))))
        if is_overlap.any()
        else math.nan,
        "rho_pi_b2_true": len(truth_in) / area * math.pi * radius**2,
        "rho_pi_b2_count": segmentation.rho_pi_b2,
        "rho_pi_b2_corrected": getattr(segmentation, "rho_pi_b2_corrected", math.nan),
        "covered_true": picture.covered_fraction,
        "rho_pi_b2_covered_true": -math.log1p(-picture.covered_fraction),
        "rho_pi_b2_covered": segmentation.rho_pi_b2_covered,
        "b_um": segmentation.b_um,
    }
