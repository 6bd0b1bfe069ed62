"""Speed and accuracy of the fast engine against the paper's Euler scheme (issue 3, "Speed").

For each set-up (B l/v0 = 100 at rho pi l^2 = 1.17; B l/v0 = 5 with a hard core b = 0.5 l
at rho pi l^2 = 2.05) both engines run the same lattice and the same starts on one core
over a short horizon; accuracy is the distance of the final positions (and headings) to a
converged run (fast engine at tol = 1e-13, itself checked against tol = 1e-12). The
fast engine runs at tolerances from 1e-9 (default) to 1e-1; the equal-accuracy ratio is the
one at the loosest tolerance whose median and 90th-percentile position errors are both no
larger than the reference engine's.
Throughput is simulated particle-time per CPU second of one core (particles x l/v0 per s).
Then the wall time of the paper's B l/v0 = 100 study (1000 rollers to t = 1e4 l/v0 at one
density) on 2 cores is extrapolated from a shorter run (or run for real with --full).

Usage::

    .venv/bin/python benchmarks/bench_simulate.py [--particles 32] [--horizon 5] [--full]
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
from rollers.simulate import SimParams, realization_setup, simulate, simulate_trajectories

SETUPS = {
    "B=100, rho pi l^2=1.17": {"B": 100.0, "rho_pi_l2": 1.17, "b": None},
    "B=5, b=0.5, rho pi l^2=2.05": {"B": 5.0, "rho_pi_l2": 2.05, "b": 0.5},
}
DEFAULT_TOL = 1e-9
# the fast engine's tolerances tried: the equal-accuracy ratio uses the loosest of them whose
# median and 90th-percentile errors are both no larger than the reference engine's
TOLERANCES = (1e-9, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)


def _timed(run, min_seconds: float = 0.5):
    """Result of ``run()`` and its best CPU time over repeats lasting >= min_seconds.

    CPU time of this process (one numba thread), not wall time: the benchmark machine is
    shared, and waiting for a core is not work done by the engine.
    """
    best = np.inf
    spent = 0.0
    result = None
    while spent < min_seconds or result is None:
        start = time.process_time()
        result = run()
        elapsed = time.process_time() - start
        best = min(best, elapsed)
        spent += elapsed
    return result, best


def _errors(traj, converged):
    """Median, 90th percentile and max of the final position error; median heading error."""
    position = np.hypot(traj.x[:, -1] - converged.x[:, -1], traj.y[:, -1] - converged.y[:, -1])
    heading = np.abs(traj.theta[:, -1] - converged.theta[:, -1])
    return np.median(position), np.percentile(position, 90), position.max(), np.median(heading)


def compare(name: str, model: dict, n_particles: int, horizon: float) -> None:
    params = SimParams(**model, box=50.0, n_particles=n_particles, t_max=horizon, dt_out=horizon)
    lattice, start_xy, start_theta, _ = realization_setup(params, 0)
    times = params.output_times()

    def run(engine: str, **kwargs):
        return simulate_trajectories(
            lattice, start_xy, start_theta, times, B=params.B, engine=engine, threads=1, **kwargs
        )

    run("fast")  # compile outside the timings
    run("reference", dt_scale=100.0)
    converged = run("fast", tol=1e-13)
    check = run("fast", tol=1e-12)
    ref, ref_s = _timed(lambda: run("reference"), min_seconds=1.0)
    rows = [("reference", None, ref, ref_s)]
    for tol in TOLERANCES:
        traj, seconds = _timed(lambda tol=tol: run("fast", tol=tol))
        label = f"fast {tol:.0e}" + (" (default)" if tol == DEFAULT_TOL else "")
        rows.append((label, tol, traj, seconds))
    work = n_particles * horizon
    print(f"\n{name}: {n_particles} rollers x {horizon:g} l/v0, box 50 l, one core (CPU time)")
    print(
        f"  converged run (tol 1e-13) vs tol 1e-12: max |dr| = {_errors(check, converged)[2]:.1e} l"
    )
    print(
        "  engine               particle-l/v0 per s   vs ref   median |dr|   90% |dr|"
        "   max |dr|   median |dtheta|"
    )
    ref_med, ref_p90, _, _ = _errors(ref, converged)
    matched = None  # loosest tolerance at least as accurate as the reference
    for label, tol, traj, seconds in rows:
        med, p90, worst, dth = _errors(traj, converged)
        print(
            f"  {label:<19}  {work / seconds:>20.4g}   {ref_s / seconds:>5.0f}x   {med:>11.1e}"
            f"   {p90:>8.1e}   {worst:>8.1e}   {dth:>14.1e}"
        )
        if tol is not None and med <= ref_med and p90 <= ref_p90:
            if matched is None or tol > matched[0]:
                matched = (tol, seconds, med, p90)
    default_s = next(seconds for _, tol, _, seconds in rows if tol == DEFAULT_TOL)
    print(
        f"  speed ratio fast (tol {DEFAULT_TOL:.0e}, default) / reference = "
        f"{ref_s / default_s:.0f}x"
    )
    if matched is None:
        print("  EQUAL ACCURACY: no tolerance tried is as accurate as the reference")
    else:
        tol, seconds, med, p90 = matched
        print(
            f"  EQUAL ACCURACY: fast / reference = {ref_s / seconds:.0f}x at tol {tol:.0e}, the "
            f"loosest with median {med:.1e} <= {ref_med:.1e} l and 90% {p90:.1e} <= {ref_p90:.1e} l"
        )
    # fixed cost of one call (cell lists, seeds, dispatch: paid once per call, not per l/v0)
    _, setup_s = _timed(
        lambda: simulate_trajectories(
            lattice, start_xy, start_theta, np.array([0.0, 1e-9]), B=params.B, threads=1
        )
    )
    print(
        f"  fixed cost per call (t_max -> 0): {setup_s * 1e3:.2f} ms, included in every fast "
        f"time above (reference {ref_s * 1e3:.0f} ms)"
    )
    fast = rows[[tol for _, tol, _, _ in rows].index(DEFAULT_TOL)][2]
    print(
        f"  work at the default tol: "
        f"fast {fast.stats['steps']} RK steps ({fast.stats['rejected']} rejected), "
        f"{fast.stats['events']} events, {fast.stats['flights']} exact flights; "
        f"reference {ref.stats['steps']} Euler steps"
    )


def paper_study(full: bool, n_particles: int = 100, t_max: float = 1000.0) -> None:
    params = SimParams(
        B=100.0,
        rho_pi_l2=1.17,
        box=200.0,
        dt_out=None,
        points_per_decade=20,
        n_particles=1000 if full else n_particles,
        t_max=1e4 if full else t_max,
    )
    start = time.perf_counter()
    table = simulate(params, progress=False, threads=2)
    wall = time.perf_counter() - start
    done = params.n_particles * params.t_max
    print("\nPaper's B=100 study at rho pi l^2 = 1.17 on 2 cores (log output, 20 per decade):")
    print(
        f"  ran {params.n_particles} rollers to t = {params.t_max:g}: {wall:.1f} s wall "
        f"({done / wall:.3g} particle-l/v0 per s), table {len(table)} rows"
    )
    if not full:
        estimate = wall * (1000 * 1e4) / done
        print(
            f"  EXTRAPOLATED (linear in particles x time) to 1000 rollers to t = 1e4: "
            f"{estimate:.0f} s = {estimate / 3600:.2f} h"
        )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"  peak resident memory of this process: {peak:.0f} MB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=32)
    parser.add_argument("--horizon", type=float, default=5.0)
    parser.add_argument("--full", action="store_true", help="run the paper study for real")
    args = parser.parse_args()
    for name, model in SETUPS.items():
        compare(name, model, args.particles, args.horizon)
    paper_study(args.full)


if __name__ == "__main__":
    main()
