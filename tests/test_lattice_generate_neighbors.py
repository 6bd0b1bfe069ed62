"""Cell-list neighbour queries (lattice/neighbors.py) against brute force with images."""

import numpy as np
import pytest
from rollers.lattice import CellList, Lattice, poisson_lattice

from rollers.core import InputError


def _brute(centers, box, point, radius):
    d = centers - np.asarray(point)
    d -= np.asarray(box) * np.round(d / np.asarray(box))
    return np.flatnonzero((d**2).sum(1) < radius**2), d


@pytest.mark.parametrize("box", [(10.0, 10.0), (7.3, 4.1), (30.0, 12.5)])
def test_query_matches_brute_force_with_periodic_images(box):
    lat = poisson_lattice(rho=3.0, box=box, seed=5)
    cells = CellList(lat)
    rng = np.random.default_rng(0)
    for point in rng.uniform(-50, 50, size=(200, 2)):  # unwrapped points, far outside
        for radius in (0.3, 1.0, 1.6):
            idx, disp = cells.query(point, radius)
            want, d = _brute(lat.centers, box, point, radius)
            order = np.argsort(idx)
            np.testing.assert_array_equal(idx[order], want)
            np.testing.assert_allclose(disp[order], d[want], atol=1e-9)


def test_window_lattice_refused():
    lat = Lattice(centers=np.zeros((1, 2)), l=1.0, window=(0, 1, 0, 1))
    with pytest.raises(InputError, match="periodic"):
        CellList(lat)
