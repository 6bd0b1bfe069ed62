"""Radial density around obstacles, its plateau, and the exact window areas (Fig. 1a)."""

import math

import numpy as np
import pandas as pd
import pytest
from rollers.analysis import disc_rectangle_area, make_table, plateau_range, radial_density
from rollers.lattice import Lattice
from scipy.spatial import cKDTree

from rollers.core import InputError


def _points_table(xy, window):
    raw = pd.DataFrame({"particle": np.arange(len(xy)), "frame": 0, "x": xy[:, 0], "y": xy[:, 1]})
    return make_table(raw, length_unit="um", time_unit="s", dt=1.0, window=window)


def test_window_area_is_exact():
    rect = (0.0, 3.0, 0.0, 2.0)
    inner = disc_rectangle_area([[1.5, 1.0]], [0.5, 1.0], rect)
    np.testing.assert_allclose(inner[0], np.pi * np.array([0.25, 1.0]))
    corner = disc_rectangle_area([[0.0, 0.0]], [1.0], rect)
    assert corner[0, 0] == pytest.approx(np.pi / 4)
    edge = disc_rectangle_area([[1.5, 0.0]], [1.0], rect)
    assert edge[0, 0] == pytest.approx(np.pi / 2)
    whole = disc_rectangle_area([[1.0, 1.0]], [10.0], rect)
    assert whole[0, 0] == pytest.approx(6.0)
    outside = disc_rectangle_area([[10.0, 10.0]], [1.0], rect)
    assert outside[0, 0] == 0.0


def test_uniform_points_around_random_centres_give_one():
    rng = np.random.default_rng(4)
    window = (0.0, 1000.0, 0.0, 1000.0)
    points = rng.uniform(0, 1000, (200_000, 2))
    centres = rng.uniform(0, 1000, (60, 2))  # some near the edges: the area correction matters
    table = _points_table(points, window)
    g = radial_density(table, centres, r_max=100.0, bins=20, far=None)
    z = (g["g"] - 1) / g["g_err"]
    assert np.all(np.abs(z) < 4), z
    assert abs(np.mean(z)) < 1.0 and 0.3 < np.std(z) < 2.0
    # Normalised far away, it is 1 there by construction and still 1 everywhere.
    far = radial_density(table, centres, r_max=100.0, bins=20)
    assert np.all(np.abs(far["g"] - 1) < 4 * far["g_err"])
    assert far.attrs["n_centers"] == 60 and far["r"].iat[0] == pytest.approx(2.5)


def test_depletion_zone_sets_the_plateau_range():
    rng = np.random.default_rng(5)
    window = (0.0, 2000.0, 0.0, 2000.0)
    grid = np.arange(200.0, 2000.0, 400.0)
    centres = np.stack(np.meshgrid(grid, grid), axis=-1).reshape(-1, 2)  # 25 posts
    points = rng.uniform(0, 2000, (1_000_000, 2))
    dist = cKDTree(centres).query(points)[0]
    keep = rng.random(len(points)) < np.clip((dist - 10.0) / 10.0, 0, 1)  # 0 in, 1 beyond 20
    lattice = Lattice(centers=centres, l=20.0, b=10.0, window=window, length_unit="um")
    g = radial_density(_points_table(points[keep], window), lattice, r_max=60.0, bins=30)
    assert g["g"].iat[0] == 0.0
    assert plateau_range(g) == pytest.approx(20.0, abs=3.0)
    # The plain-array form.
    assert plateau_range(g["r"], g["g"]) == plateau_range(g)


def test_plateau_range_constructed_and_errors():
    r = np.arange(10) + 0.5
    g = np.array([0, 0.2, 0.5, 1.3, 1.05, 1.0, 0.98, 1.02, 1.0, 1.0])
    assert plateau_range(r, g) == 4.5
    assert plateau_range(r, g, tol=0.6) == 2.5
    assert math.isnan(plateau_range(r, np.r_[g[:-1], 3.0], plateau=1.0))
    table = _points_table(np.array([[1.0, 1.0], [2.0, 2.0]]), (0, 3, 0, 3))
    with pytest.raises(InputError, match="centre"):
        radial_density(table, np.zeros((0, 2)), 1.0)
