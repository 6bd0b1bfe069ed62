"""Cluster extent: the region explored by all rollers and its largest dimension (Figs. 1b-e).

The explored region is the union of discs of radius ``a`` (the roller radius) swept along
every trajectory, consecutive positions joined by straight segments: the Minkowski sum of
the trajectories' polylines with a disc. It is rasterised (OpenCV draws the centre lines,
its distance transform dilates them by ``a``), split into 8-connected components
(``cv2.connectedComponentsWithStats``), and each component's maximal dimension is its
maximum Feret diameter as ``skimage.measure.regionprops(...).feret_diameter_max``
defines it (:func:`feret_diameter`: the same within a pixel, from the convex hull only).
``l_c`` is the largest of them and ``L`` the width of the observation window.

Because the Feret diameter of a cluster filling a square window is its diagonal,
``l_c / L`` reaches ``sqrt(2)`` (not 1) when the explored region percolates in every
direction; a single straight crossing parallel to a side gives about 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd
from rollers.analysis.table import physical_units, validate_table

from rollers.core import InputError, check_positive

_SHIFT = 4  # sub-pixel bits of the OpenCV polylines
_MAX_PIXELS = 4096


@dataclass(frozen=True)
class ClusterExtent:
    """The explored region of a table and its connected components.

    Attributes
    ----------
    labels : ndarray of int32, shape (ny, nx)
        Component label of each raster pixel (0: not visited); row 0 is ``ymin``.
    extents : ndarray
        Maximum Feret diameter of component ``k + 1`` in the table's length unit.
    largest : int
        Label of the component of largest extent (0 if none).
    l_c : float
        Its extent.
    L : float
        Width of the observation window.
    l_c_over_L : float
    window : (xmin, xmax, ymin, ymax)
        Region rasterised.
    pixel : float
        Raster pixel size (length unit).
    radius : float
        Disc radius ``a`` swept along the trajectories.
    covered_fraction : float
        Fraction of the window visited.
    """

    labels: np.ndarray
    extents: np.ndarray
    largest: int
    l_c: float
    L: float
    l_c_over_L: float
    window: tuple[float, float, float, float]
    pixel: float
    radius: float
    covered_fraction: float

    @property
    def n_components(self) -> int:
        return len(self.extents)


def cluster_extent(
    table: pd.DataFrame,
    radius: float,
    window: tuple[float, float, float, float] | None = None,
    pixel: float | None = None,
    max_gap_frames: int = 10,
) -> ClusterExtent:
    """Connected clusters of the region visited by the rollers, and ``l_c / L`` (Fig. 1b-e).

    Parameters
    ----------
    table : DataFrame
        Trajectory table.
    radius : float
        Roller radius ``a`` (length unit of the table): each position covers a disc of it.
    window : (xmin, xmax, ymin, ymax), optional
        Observation window (default: ``table.attrs["window"]``, else the bounding box of
        the positions grown by ``radius``). ``L = xmax - xmin``; positions outside are
        clipped away.
    pixel : float, optional
        Raster pixel size (default ``radius / 2``, coarsened so that the raster is at most
        4096 pixels wide).
    max_gap_frames : int
        Consecutive samples at most this many frames apart are joined by a segment;
        beyond, the trajectory is cut (it may have left the window and come back).

    Returns
    -------
    ClusterExtent

    Raises
    ------
    InputError
        On an empty table or a non-positive radius.
    """
    table = physical_units(validate_table(table))
    if len(table) == 0:
        raise InputError("cluster_extent: the trajectory table is empty")
    radius = check_positive("radius", radius)
    x = table["x"].to_numpy(dtype=np.float64)
    y = table["y"].to_numpy(dtype=np.float64)
    win = _window(window if window is not None else table.attrs.get("window"), x, y, radius)
    xmin, xmax, ymin, ymax = win
    width, height = xmax - xmin, ymax - ymin
    if pixel is None:
        pixel = max(radius / 2.0, max(width, height) / _MAX_PIXELS)
    pixel = check_positive("pixel", pixel)
    nx, ny = max(1, math.ceil(width / pixel)), max(1, math.ceil(height / pixel))
    if nx * ny > 2.5e8:
        raise InputError(f"raster of {nx} x {ny} pixels is too large; choose a larger pixel")
    lines = np.zeros((ny, nx), dtype=np.uint8)
    # Pixel (i, j) covers [xmin + j p, xmin + (j + 1) p); OpenCV draws at pixel centres.
    px = np.clip((x - xmin) / pixel - 0.5, -1e6, 1e6)
    py = np.clip((y - ymin) / pixel - 0.5, -1e6, 1e6)
    scale = 1 << _SHIFT
    pts = np.rint(np.stack((px, py), axis=1) * scale).astype(np.int32)
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    cut = np.flatnonzero((np.diff(particle) != 0) | (np.diff(frame) > max_gap_frames)) + 1
    runs = np.split(pts, cut)
    # A lone sample is drawn as a zero-length segment.
    polylines = [r if len(r) > 1 else np.repeat(r, 2, axis=0) for r in runs]
    cv2.polylines(lines, polylines, isClosed=False, color=255, thickness=1, shift=_SHIFT)
    # Distance of every pixel to the nearest centre-line pixel (the zeros of the input).
    distance = cv2.distanceTransform(cv2.bitwise_not(lines), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    region = np.less_equal(distance, radius / pixel).view(np.uint8)
    n_labels, labels, stats, _ = cv2.connectedComponentsWithStats(
        region, connectivity=8, ltype=cv2.CV_32S
    )
    extents = np.array(
        [_feret(labels, k, stats[k]) * pixel for k in range(1, n_labels)], dtype=np.float64
    )
    if len(extents):
        k = int(np.argmax(extents))
        largest, l_c = k + 1, float(extents[k])
    else:
        largest, l_c = 0, 0.0
    return ClusterExtent(
        labels=labels,
        extents=extents,
        largest=int(largest),
        l_c=l_c,
        L=float(width),
        l_c_over_L=l_c / float(width),
        window=win,
        pixel=float(pixel),
        radius=radius,
        covered_fraction=float(np.count_nonzero(region) / region.size),
    )


def feret_diameter(mask: np.ndarray) -> float:
    """Maximum Feret diameter of a binary region, in pixels, as skimage measures it.

    ``skimage.measure.regionprops(...).feret_diameter_max`` takes the largest distance
    between the vertices of the 0.5-level contour of the region's rasterised convex hull;
    for a binary image these are midpoints of edges between region and background pixels.
    It compares all contour points pairwise (O(n^2): seconds for a cluster spanning the
    field of view). Here the edge midpoints of the region itself go through
    ``cv2.convexHull`` and only the hull vertices are compared: the same value up to the
    rasterisation of skimage's hull (less than a pixel).
    """
    mask = np.ascontiguousarray(mask, dtype=np.uint8)
    # Hull vertices are among the edge midpoints of the outer boundary pixels: take the
    # four midpoints of every pixel on the outer contours (the inner ones lie inside).
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return 0.0
    border = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float32)
    offsets = np.array([[0.5, 0], [-0.5, 0], [0, 0.5], [0, -0.5]], dtype=np.float32)
    pts = (border[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
    if len(pts) == 0:
        return 0.0
    hull = cv2.convexHull(pts.reshape(-1, 1, 2)).reshape(-1, 2).astype(np.float64)
    if len(hull) < 2:
        return 0.0
    diff = hull[:, None, :] - hull[None, :, :]
    return float(np.sqrt((diff**2).sum(axis=-1).max()))


def _feret(labels: np.ndarray, k: int, stat: np.ndarray) -> float:
    x0, y0, w, h = (int(v) for v in stat[:4])
    return feret_diameter(labels[y0 : y0 + h, x0 : x0 + w] == k)


def _window(window, x, y, radius) -> tuple[float, float, float, float]:
    if window is None:
        return (
            float(x.min() - radius),
            float(x.max() + radius),
            float(y.min() - radius),
            float(y.max() + radius),
        )
    xmin, xmax, ymin, ymax = (float(v) for v in window)
    if not (xmax > xmin and ymax > ymin) or not all(
        math.isfinite(v) for v in (xmin, xmax, ymin, ymax)
    ):
        raise InputError(
            f"window must be finite (xmin, xmax, ymin, ymax) with max > min, got {window}"
        )
    return xmin, xmax, ymin, ymax
