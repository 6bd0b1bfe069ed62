"""Void percolation of overlapping discs: exact Voronoi thresholds against Mertens & Moore."""

import math

import numpy as np
import pytest
from rollers.lattice.core import Lattice
from rollers.lattice.generate import poisson_lattice
from rollers.lattice.percolation import (
    MERTENS_MOORE_PHI_C,
    critical_density,
    largest_free_cluster_fraction,
    percolates,
    percolation_sweep,
    threshold_samples,
    voronoi_network,
    wrapping_radius,
)

from rollers.core import InputError


def test_periodic_voronoi_network_has_torus_topology():
    lattice = poisson_lattice(rho=1.0, box=30.0, l=1.0, seed=4)
    network = voronoi_network(lattice)
    # Euler on the torus with three edges per vertex: V = 2 n, E = 3 n
    assert len(network.vertices) == 2 * lattice.n
    assert len(network.edges) == 3 * lattice.n
    assert np.all(network.clearance > 0)


def test_edge_clearance_is_the_distance_to_the_nearest_centre():
    lattice = poisson_lattice(rho=1.0, box=20.0, l=1.0, seed=5)
    network = voronoi_network(lattice)
    from scipy.spatial import cKDTree

    tiles = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)]) * 20.0
    tree = cKDTree((lattice.centers[None] + tiles[:, None]).reshape(-1, 2))
    # the clearance never exceeds the distance from either end vertex to the nearest centre
    ends = tree.query(network.vertices[network.edges].reshape(-1, 2))[0].reshape(-1, 2)
    assert np.all(network.clearance <= ends.min(axis=1) + 1e-9)


def test_threshold_matches_mertens_moore():
    """phi_c = rho pi r_c^2 from exact per-lattice wrapping radii (along x and along y),
    4000 posts x 40 seeds."""
    samples = threshold_samples(n_obstacles=4000, seeds=40, direction="xy")
    phi_c = samples["phi_c"].mean()
    error = samples["phi_c"].std() / math.sqrt(len(samples))
    print(f"phi_c = {phi_c:.4f} +- {error:.4f} (Mertens & Moore {MERTENS_MOORE_PHI_C})")
    assert abs(phi_c - MERTENS_MOORE_PHI_C) < 0.02
    assert error < 0.01


@pytest.mark.slow
def test_threshold_precise():
    samples = threshold_samples(n_obstacles=16000, seeds=150, direction="x")
    phi_c = samples["phi_c"].mean()
    error = samples["phi_c"].std() / math.sqrt(len(samples))
    print(f"phi_c = {phi_c:.4f} +- {error:.4f} (Mertens & Moore {MERTENS_MOORE_PHI_C})")
    assert abs(phi_c - MERTENS_MOORE_PHI_C) < max(0.01, 3 * error)


def test_critical_density_is_where_a_roller_stops_percolating():
    """rho_c pi b^2 = phi_L (b/(b+a))^2 (0.73 for the reference a = 2.4 um, b = 10 um, as
    the paper says), checked against the Voronoi percolation of the roller's centre: 20%
    below it a roller of radius a crosses a 60 b box, 20% above it does not (~1000 posts:
    the finite-size width of the threshold is ~8%)."""
    a, b = 2.4, 10.0
    rho_c = critical_density(a, b)
    assert rho_c == pytest.approx(0.73, abs=0.005)
    crossings = {}
    for factor in (0.8, 1.2):
        lattices = [
            poisson_lattice(
                rho_pi_b2=factor * rho_c, box=60 * b, l=2 * b, b=b, seed=s, length_unit="um"
            )
            for s in range(10)
        ]
        crossings[factor] = sum(percolates(x, tracer_radius=a, direction="x") for x in lattices)
    assert crossings == {0.8: 10, 1.2: 0}
    assert critical_density(0.0, b) == MERTENS_MOORE_PHI_C
    with pytest.raises(InputError, match="post radius"):
        critical_density(a, 0.0)


def test_percolates_below_and_not_above_threshold():
    lattice = poisson_lattice(rho_pi_b2=0.9, box=80.0, l=2.0, b=1.0, seed=1)
    dense = poisson_lattice(rho_pi_b2=1.5, box=80.0, l=2.0, b=1.0, seed=1)
    assert percolates(lattice, direction="x")
    assert not percolates(dense, direction="x")
    # a roller of radius a sees discs of radius b + a: phi = 0.9 (1 + 0.35)^2 = 1.64
    assert not percolates(lattice, tracer_radius=0.35)


def test_wrapping_radius_is_the_exact_switch():
    lattice = poisson_lattice(rho=1.0, box=25.0, l=1.0, seed=2)
    r_c = wrapping_radius(lattice, "x")
    assert percolates(lattice, radius=r_c * 0.999, direction="x")
    assert not percolates(lattice, radius=r_c * 1.001, direction="x")


def test_window_spanning_left_right():
    # a wall of posts 0.96 apart across the window: closed to discs of radius 0.6 from
    # left to right (not from bottom to top), open to discs of radius 0.4
    ys = np.linspace(0.2, 9.8, 11)
    wall = Lattice(
        np.c_[np.full_like(ys, 5.0), ys], l=2.0, b=0.6, window=(0, 10, 0, 10), length_unit="um"
    )
    assert not percolates(wall, direction="x")
    assert percolates(wall, direction="y")
    assert percolates(wall, radius=0.4, direction="x")


def test_largest_cluster_fraction_drops_across_the_threshold():
    low = poisson_lattice(rho_pi_b2=0.6, box=60.0, l=2.0, b=1.0, seed=3)
    high = poisson_lattice(rho_pi_b2=1.6, box=60.0, l=2.0, b=1.0, seed=3)
    assert largest_free_cluster_fraction(low) > 0.98
    assert largest_free_cluster_fraction(high) < 0.3


def test_sweep_gives_a_falling_wrapping_probability():
    sweep = percolation_sweep([0.8, 1.128, 1.5], n_obstacles=1000, seeds=10)
    probability = sweep["wrapping_probability"].to_numpy()
    assert probability[0] == 1.0 and probability[-1] == 0.0
    assert 0.0 < probability[1] < 1.0


def test_bad_inputs():
    window = Lattice(np.zeros((2, 2)), l=1.0, window=(0, 1, 0, 1), length_unit="um")
    with pytest.raises(InputError, match="periodic"):
        wrapping_radius(window)
    with pytest.raises(InputError, match="radius"):
        percolates(window)
    with pytest.raises(InputError, match="direction"):
        wrapping_radius(poisson_lattice(rho=1.0, box=10.0, seed=0), "z")
