"""Tests of the Poisson lattice generator (lattice/generate.py)."""

import math

import numpy as np
import pytest
from rollers.lattice import poisson_lattice, poisson_lattice_reduced

from rollers.core import InputError


def test_same_seed_same_lattice_and_centres_in_box():
    first = poisson_lattice(rho_pi_l2=1.17, box=(30.0, 20.0), seed=3)
    again = poisson_lattice(rho_pi_l2=1.17, box=(30.0, 20.0), seed=3)
    other = poisson_lattice(rho_pi_l2=1.17, box=(30.0, 20.0), seed=4)
    np.testing.assert_array_equal(first.centers, again.centers)
    assert first.n != other.n or not np.array_equal(first.centers, other.centers)
    assert first.box == (30.0, 20.0)
    assert (first.centers >= 0).all()
    assert (first.centers[:, 0] < 30).all() and (first.centers[:, 1] < 20).all()


def test_density_forms_agree_and_count_is_poisson():
    # mean count rho*A = 2.05/pi * 400 ~ 261; over 200 draws the mean is within 4 sigma
    counts = [poisson_lattice(rho_pi_l2=2.05, box=20.0, seed=s).n for s in range(200)]
    expected = 2.05 / math.pi * 400
    assert abs(np.mean(counts) - expected) < 4 * math.sqrt(expected / 200)
    assert abs(np.var(counts) / expected - 1) < 0.35  # Poisson: variance = mean
    by_b = poisson_lattice(rho_pi_b2=0.5, b=0.5, box=20.0, seed=1)
    by_rho = poisson_lattice(0.5 / (math.pi * 0.25), box=20.0, b=0.5, seed=1)
    np.testing.assert_array_equal(by_b.centers, by_rho.centers)
    reduced = poisson_lattice_reduced(rho_pi_l2=2.05, box=20.0, seed=0)
    assert reduced.l == 1.0 and reduced.n == counts[0]


def test_uniform_in_box():
    lat = poisson_lattice(rho=50.0, box=10.0, seed=0)
    hist, _ = np.histogram(lat.centers[:, 0], bins=10, range=(0, 10))
    expected = lat.n / 10
    chi2 = ((hist - expected) ** 2 / expected).sum()
    assert chi2 < 30  # 9 dof, p ~ 4e-4


def test_zero_density_is_empty():
    assert poisson_lattice(rho=0.0, box=10.0, seed=0).n == 0


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"rho": -1.0}, "rho"),
        ({}, "density"),
        ({"rho": 1.0, "rho_pi_l2": 1.0}, "once"),
        ({"rho_pi_b2": 1.0}, "hard-core"),
        ({"rho": 1.0, "b": 2.0}, "b = 2"),
        ({"rho": 1.0, "box": -5.0}, "box"),
    ],
)
def test_bad_input_refused(kwargs, word):
    with pytest.raises(InputError, match=word):
        poisson_lattice(**kwargs)
