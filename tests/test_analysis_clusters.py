"""Cluster extent on constructed cases (Fig. 1b-e)."""

import numpy as np
import pandas as pd
import pytest
from rollers.analysis import cluster_extent, make_table
from rollers.analysis.clusters import feret_diameter
from skimage.measure import label, regionprops

from rollers.core import InputError

A = 2.4  # roller radius, um


def _table(parts, window):
    frames = [
        pd.DataFrame({"particle": p, "frame": np.arange(len(xy)), "x": xy[:, 0], "y": xy[:, 1]})
        for p, xy in enumerate(parts)
    ]
    return make_table(pd.concat(frames), length_unit="um", time_unit="s", dt=1 / 188, window=window)


def test_one_straight_trajectory_across_the_window_spans_it():
    L = 2400.0
    x = np.linspace(0, L, 2000)
    table = _table([np.stack((x, np.full_like(x, 1200.0)), axis=1)], (0, L, 0, L))
    res = cluster_extent(table, A)
    assert res.n_components == 1 and res.largest == 1
    assert res.L == L
    assert res.l_c_over_L == pytest.approx(1.0, abs=0.01)
    # The band is 2a wide: covered fraction ~ 2a / L.
    assert res.covered_fraction == pytest.approx(2 * A / L, rel=0.3)
    assert res.labels.shape == (2000, 2000) and res.pixel == A / 2


def test_disjoint_small_loops_have_the_loop_diameter_plus_2a():
    d = 60.0
    phi = np.linspace(0, 2 * np.pi, 400)
    centres = [(300, 300), (900, 500), (500, 1500), (1700, 1700)]
    loops = [
        np.stack((cx + d / 2 * np.cos(phi), cy + d / 2 * np.sin(phi)), axis=1) for cx, cy in centres
    ]
    res = cluster_extent(_table(loops, (0, 2400, 0, 2400)), A, pixel=0.5)
    assert res.n_components == 4
    np.testing.assert_allclose(res.extents, d + 2 * A, atol=2 * res.pixel)
    assert res.l_c == pytest.approx(d + 2 * A, abs=2 * res.pixel)
    assert res.l_c_over_L == pytest.approx((d + 2 * A) / 2400, rel=0.02)


def test_long_gaps_are_not_joined_and_the_largest_cluster_wins():
    # One roller seen on both sides of a 50-frame gap: two clusters, not a bridge.
    first = np.stack((np.linspace(100, 200, 50), np.full(50, 500.0)), axis=1)
    second = np.stack((np.linspace(900, 1300, 50), np.full(50, 500.0)), axis=1)
    raw = pd.DataFrame(
        {
            "particle": 0,
            "frame": np.r_[np.arange(50), np.arange(100, 150)],
            "x": np.r_[first[:, 0], second[:, 0]],
            "y": np.r_[first[:, 1], second[:, 1]],
        }
    )
    table = make_table(raw, length_unit="um", time_unit="s", dt=0.01, window=(0, 1400, 0, 1000))
    res = cluster_extent(table, A, max_gap_frames=10)
    assert res.n_components == 2
    assert res.l_c == pytest.approx(400 + 2 * A, abs=2 * res.pixel)
    joined = cluster_extent(table, A, max_gap_frames=100)
    assert joined.n_components == 1
    assert joined.l_c == pytest.approx(1200 + 2 * A, abs=2 * joined.pixel)


def test_empty_input_and_bad_radius_are_errors():
    table = _table([np.array([[1.0, 1.0], [2.0, 2.0]])], (0, 10, 0, 10))
    with pytest.raises(InputError, match="empty"):
        cluster_extent(table.iloc[:0], A)
    with pytest.raises(InputError, match="radius"):
        cluster_extent(table, 0.0)
    with pytest.raises(InputError, match="window"):
        cluster_extent(table, A, window=(0, -1, 0, 1))


def test_feret_matches_skimage_within_a_pixel():
    rng = np.random.default_rng(0)
    from scipy import ndimage

    for _ in range(10):
        blob = ndimage.binary_dilation(rng.random((80, 90)) > 0.997, iterations=4)
        region = label(blob) == 1
        if not region.any():
            continue
        ref = regionprops(region.astype(np.uint8))[0].feret_diameter_max
        assert feret_diameter(region) == pytest.approx(ref, abs=1.0)
