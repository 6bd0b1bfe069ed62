"""Roller-obstacle scattering: the fast engine against the paper's Euler scheme, symmetry,
channels between overlapping discs, the hard core and the periodic box."""

import numpy as np
import pytest
from rollers.lattice import Lattice, poisson_lattice
from rollers.simulate import SimParams, realization_setup, simulate_trajectories
from scipy.spatial import cKDTree

CENTRE = 10.0
ONE = Lattice(centers=np.array([[CENTRE, CENTRE]]), l=1.0, box=(20.0, 20.0))
HORIZON = 2.3  # from 1.01 l before the centre, long enough to leave the disc


def _deflection(lattice, B, impact, engine="fast", shift=None, **kwargs):
    """Final heading of rollers launched along +x at ``impact`` above the centre."""
    start_x = np.full(len(impact), CENTRE - 1.01) - (0.0 if shift is None else shift)
    traj = simulate_trajectories(
        lattice,
        np.c_[start_x, CENTRE + np.asarray(impact)],
        np.zeros(len(impact)),
        np.array([0.0, HORIZON + (0.0 if shift is None else shift.max())]),
        B=B,
        engine=engine,
        **kwargs,
    )
    return traj.theta[:, -1]


def _reference_extrapolated(B, impact, scales, n_phases):
    """Euler deflection extrapolated to dt -> 0 (least-squares line in dt).

    Euler's error at a disc boundary depends on where the last step before it falls; the
    starts are shifted along the (exactly straight) approach by fractions of a step so
    that this phase averages out and the remaining error is linear in dt.
    """
    rng = np.random.default_rng(0)
    means = []
    for scale in scales:
        dt = 1e-3 / B * scale
        shift = (np.arange(n_phases) + rng.random(n_phases)) / n_phases * dt
        theta = _deflection(
            ONE,
            B,
            np.repeat(impact, n_phases),
            engine="reference",
            shift=np.tile(shift, len(impact)),
            dt_scale=scale,
        )
        means.append(theta.reshape(len(impact), n_phases).mean(axis=1))
    fit = np.polyfit(np.asarray(scales), np.asarray(means), 1)
    return fit[1]


def _check_against_reference(B, impact, scales, n_phases):
    fast = _deflection(ONE, B, impact, tol=1e-11)
    converged = _reference_extrapolated(B, impact, scales, n_phases)
    np.testing.assert_allclose(fast, converged, atol=1e-4, rtol=0)


def test_deflection_matches_extrapolated_reference_b5():
    _check_against_reference(5.0, np.array([0.05, 0.3, 0.7, 0.95]), [0.5, 0.25, 0.125, 0.0625], 16)


def test_deflection_matches_extrapolated_reference_b100_quick():
    _check_against_reference(100.0, np.array([0.3, 0.8]), [0.5, 0.25, 0.125], 4)


@pytest.mark.slow
def test_deflection_matches_extrapolated_reference_b100():
    impact = np.array([0.05, 0.3, 0.7, 0.95])
    _check_against_reference(100.0, impact, [0.5, 0.25, 0.125, 0.0625], 16)


@pytest.mark.parametrize("B", [5.0, 100.0])
def test_deflection_is_odd_in_impact_parameter_and_head_on_turns_back(B):
    impact = np.linspace(0.02, 0.98, 25)
    up = _deflection(ONE, B, impact)
    down = _deflection(ONE, B, -impact)
    np.testing.assert_allclose(up, -down, atol=1e-9)
    assert (up > 0).all()  # turned away from the obstacle, which is below
    # nearly head-on: turned back (heading reversed). Exactly head-on is an unstable
    # fixed point, left at rate ~B: at B l/v0 = 5 an impact of 1e-6 l barely grows.
    near = _deflection(ONE, B, np.array([0.01, 0.05]))
    assert (np.abs(near) > (0.95 if B == 100.0 else 0.6) * np.pi).all()
    assert abs(_deflection(ONE, B, np.array([1.001]))[0]) < 1e-12  # misses the disc


def test_channel_between_overlapping_discs():
    # paper Fig. 4a inset / channeling figure: two interaction discs overlapping
    # (centres 1.9 l apart), rollers launched across the line of centres at B l/v0 = 5
    sep = 1.9
    pair = Lattice(
        centers=np.array([[CENTRE, CENTRE - sep / 2], [CENTRE, CENTRE + sep / 2]]),
        l=1.0,
        box=(20.0, 20.0),
    )
    offsets = np.array([0.0, 0.05, 0.1, 0.15, 0.3, 0.4])
    traj = simulate_trajectories(
        pair, np.c_[np.full(6, CENTRE - 2.0), CENTRE + offsets], np.zeros(6), [0.0, 5.0], B=5.0
    )
    theta, x_end = traj.theta[:, -1], traj.x[:, -1]
    assert abs(theta[0]) < 1e-12 and x_end[0] == pytest.approx(CENTRE + 3.0, abs=1e-12)
    assert (x_end[:4] > CENTRE + 2.0).all() and (np.abs(theta[:4]) < 0.6).all()  # through
    assert (np.abs(theta[4:]) > np.pi / 2).all()  # off the middle: turned back
    mirror = simulate_trajectories(
        pair, np.c_[np.full(6, CENTRE - 2.0), CENTRE - offsets], np.zeros(6), [0.0, 5.0], B=5.0
    )
    np.testing.assert_allclose(mirror.theta[:, -1], -theta, atol=1e-9)
    # the reference engine sees the same channel
    ref = simulate_trajectories(
        pair,
        np.c_[np.full(3, CENTRE - 2.0), CENTRE + offsets[:3]],
        np.zeros(3),
        [0.0, 5.0],
        B=5.0,
        engine="reference",
        dt_scale=0.25,
    )
    np.testing.assert_allclose(ref.theta[:, -1], theta[:3], atol=2e-3)


def test_hard_core_penetration_is_a_few_v0_over_b_hc():
    core = Lattice(centers=np.array([[CENTRE, CENTRE]]), l=1.0, b=0.5, box=(20.0, 20.0))
    impact = np.concatenate([[1e-3, 3e-3], np.linspace(0.01, 0.49, 49)])
    times = np.arange(0.0, 3.0, 2e-4)
    traj = simulate_trajectories(
        core,
        np.c_[np.full(impact.size, CENTRE - 1.5), CENTRE + impact],
        np.zeros(impact.size),
        times,
        B=5.0,
        B_hc=100.0,
    )
    depth = 0.5 - np.hypot(traj.x - CENTRE, traj.y - CENTRE).min(axis=1)
    assert depth.max() <= 4.0 / 100.0  # grows like ln(1/impact)/B_hc as impact -> 0
    # an ensemble among random posts (paper Fig. 5 set-up)
    params = SimParams(
        B=5.0, b=0.5, rho_pi_l2=2.05, box=20.0, n_particles=100, t_max=10.0, dt_out=2e-3
    )
    lattice, xy, heading, _ = realization_setup(params, 0)
    traj = simulate_trajectories(lattice, xy, heading, params.output_times(), B=5.0)
    tree = cKDTree(lattice.centers, boxsize=lattice.box)
    distance, _ = tree.query(np.mod(np.c_[traj.x.ravel(), traj.y.ravel()], 20.0))
    assert 0.5 - distance.min() <= 6.0 / 100.0


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_periodic_box_equals_tiled_box(engine):
    small = poisson_lattice(rho_pi_l2=0.8, box=6.0, seed=2)
    shifts = np.array([[0, 0], [6, 0], [0, 6], [6, 6]], dtype=float)
    tiled = Lattice(
        centers=(small.centers[None, :, :] + shifts[:, None, :]).reshape(-1, 2),
        l=1.0,
        box=(12.0, 12.0),
    )
    rng = np.random.default_rng(1)
    free = [
        p for p in rng.random((200, 2)) * 6 if cKDTree(small.centers, boxsize=6).query(p)[0] > 1
    ]
    xy = np.asarray(free[:6])
    heading = rng.random(6) * 2 * np.pi
    times = np.linspace(0, 8.0, 81)
    a = simulate_trajectories(small, xy, heading, times, B=5.0, engine=engine)
    b = simulate_trajectories(tiled, xy, heading, times, B=5.0, engine=engine)
    assert (np.abs(a.x - xy[:, :1]).max(axis=1) > 3).any()  # boundary crossed
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)
    np.testing.assert_allclose(a.y, b.y, atol=1e-7)
    np.testing.assert_allclose(a.theta, b.theta, atol=1e-7)
