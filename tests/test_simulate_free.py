"""Free flight and noise-only motion against exact results (docs/design.md section 3)."""

import numpy as np
from rollers.analysis import msd_per_particle, vacf_per_particle
from rollers.lattice import Lattice
from rollers.simulate import SimParams, simulate, simulate_trajectories


def test_free_flight_is_exact_and_speed_is_v0():
    table = simulate(
        SimParams(rho_pi_l2=0.0, n_particles=50, t_max=100.0, dt_out=1.0, seed=3), progress=False
    )
    for _, track in table.groupby("particle"):
        r = track[["x", "y"]].to_numpy()
        t = track["t"].to_numpy()
        distance = np.hypot(*(r - r[0]).T)
        np.testing.assert_allclose(distance[1:], t[1:], rtol=1e-12)
        speed = np.hypot(*np.diff(r, axis=0).T) / np.diff(t)
        np.testing.assert_allclose(speed, 1.0, rtol=1e-12)


def test_speed_is_v0_among_obstacles_for_both_engines():
    # the path length between outputs is dt_out; the chord is shorter by at most
    # (kappa dt)^2 / 24 with curvature kappa <= B times the number of discs overlapping
    params = SimParams(B=5.0, rho_pi_l2=2.0, box=10.0, n_particles=8, t_max=4.0, dt_out=0.002)
    for engine in ("fast", "reference"):
        table = simulate(params, engine=engine, progress=False)
        for _, track in table.groupby("particle"):
            step = np.hypot(np.diff(track.x), np.diff(track.y)) / 0.002
            assert step.max() <= 1.0 + 1e-9
            assert step.min() >= 1.0 - (8 * 5.0 * 0.002) ** 2 / 24


def _discrete_walk(n, a, c):
    """Exact MSD of x_{k+1} = x_k + a e(theta_k), Gaussian heading steps, c = exp(-D dt)."""
    return a**2 * (n * (1 + c) / (1 - c) - 2 * c * (1 - c**n) / (1 - c) ** 2)


def test_noise_only_msd_and_vacf_match_exact_discrete_walk():
    # noise_dt = dt_out: between kicks the flight is straight and exact, so the sampled
    # positions are exactly the discrete walk of docs/design.md
    dt, D = 0.1, 1.0
    params = SimParams(
        rho_pi_l2=0.0, D=D, n_particles=400, t_max=20.0, dt_out=dt, noise_dt=dt, seed=11
    )
    table = simulate(params, progress=False)
    lags = 40
    c = np.exp(-D * dt)
    msd = msd_per_particle(table, lags)
    vacf = vacf_per_particle(table, lags)
    n = msd.lag_frames
    for stat, exact in ((msd, _discrete_walk(n, dt, c)), (vacf, c**n)):
        mean = stat.value.mean(axis=0)
        sem = stat.value.std(axis=0, ddof=1) / np.sqrt(stat.value.shape[0])
        # lag 1 of the MSD is a^2 for every pair (sem ~ 0): allow rounding there
        assert (np.abs(mean - exact)[1:] <= 3 * sem[1:] + 1e-12 * exact[1:]).all()


def test_noise_grid_converges_to_continuous_msd():
    # fine kicks (noise_dt << 1/D): MSD -> 2 v0^2/D^2 (D t - 1 + exp(-D t))
    D = 0.5
    lattice = Lattice(centers=np.empty((0, 2)), l=1.0, box=(50.0, 50.0))
    n = 800
    rng = np.random.default_rng(0)
    times = np.array([0.0, 1.0, 4.0])
    traj = simulate_trajectories(
        lattice,
        rng.random((n, 2)),
        rng.random(n) * 6.28,
        times,
        B=5.0,
        D=D,
        noise_dt=1e-3,
        seed=5,
    )
    sq = (traj.x - traj.x[:, :1]) ** 2 + (traj.y - traj.y[:, :1]) ** 2
    exact = 2 / D**2 * (D * times - 1 + np.exp(-D * times))
    sem = sq.std(axis=0, ddof=1) / np.sqrt(n)
    assert (np.abs(sq.mean(axis=0) - exact)[1:] < 3 * sem[1:]).all()
