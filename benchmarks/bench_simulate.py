"""Speed and accuracy of the fast engine: against the paper's Euler scheme and against the
fast engine of commit 14002d7 (the baseline), side by side in one run.

For each set-up (B l/v0 = 100 at rho pi l^2 = 1.17; B l/v0 = 5 with a hard core b = 0.5 l
at rho pi l^2 = 2.05; B l/v0 = 5 at rho pi l^2 = 5.5 and 7.8, rollers started anywhere as
in paper Fig. 4) every engine runs the same lattice and the same starts on one core over a
short horizon, after a warm-up that brings the rollers to the stationary state (``--warmup``).
Accuracy is the distance of the final positions to a converged run (this
engine at tol = 1e-13, checked against tol = 1e-12). Each engine runs at tolerances from
1e-12 to 1e-2 (accuracy front); the baseline runs in a subprocess from the checkout of
commit 14002d7 (``--base``, default /work/base, pre-rename imports ``simulate._kernels``).

Printed per set-up:

* the front of each engine: CPU time per roller per l/v0, median and 90th-percentile
  position error, work counters;
* "at equal accuracy": for each baseline tolerance, the cheapest tolerance of this engine
  whose median and 90 % errors are both no larger, and the speed ratio (also net of each
  engine's fixed cost of one call, timed with no steps to take: set-up, cell list, thread);
* "at the paper's accuracy": the cheapest run of each engine at least as accurate as the
  paper's forward Euler (median and 90 %), and their ratio.

CPU time of the process (one numba thread in both processes, ``NUMBA_NUM_THREADS=1``),
best of repeats lasting >= 0.3 s: the machine is shared, and waiting for a core is not work
done by the engine. Finally the wall time of the paper's B l/v0 = 100 study (1000 rollers
to t = 1e4 at one density) on 2 cores is extrapolated from a shorter run (``--full``: run).

``--kernels HORIZON`` instead imports both engines into this process and times them
alternately over a longer horizon from the same stationary starts (minimum and median of
``--repeats``): the kernels alone, without the fixed cost of a call or the wait between
two processes that the shared machine adds to the front above.

Usage::

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_simulate.py \
        [--particles 32] [--horizon 5] [--setups dense] [--base /work/base] [--full]
    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_simulate.py --setups dense \
        --kernels 20 [--repeats 9]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rollers.simulate import SimParams, realization_setup, simulate, simulate_trajectories

SETUPS = {
    "B=100, rho pi l^2=1.17": {"B": 100.0, "rho_pi_l2": 1.17, "b": None, "placement": "outside"},
    "B=5, b=0.5, rho pi l^2=2.05": {"B": 5.0, "rho_pi_l2": 2.05, "b": 0.5, "placement": "outside"},
    "B=5, rho pi l^2=5.5": {"B": 5.0, "rho_pi_l2": 5.5, "b": None, "placement": "anywhere"},
    "B=5, rho pi l^2=7.8": {"B": 5.0, "rho_pi_l2": 7.8, "b": None, "placement": "anywhere"},
}
GROUPS = {"all": list(SETUPS), "dense": list(SETUPS)[2:], "paper": list(SETUPS)[:2]}
TOLERANCES = (1e-12, 1e-9, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
DEFAULT_TOL = 1e-9
MIN_SECONDS = 0.3

# Runs the baseline engine in its own checkout: reads the inputs from an .npz, writes the
# final states and best CPU times per tolerance to another.
_BASE_SCRIPT = """
import sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from lattice import Lattice
from simulate import simulate_trajectories
data = np.load(sys.argv[2])
lattice = Lattice(centers=data["centers"], l=1.0, b=None if data["b"] < 0 else float(data["b"]),
                  box=tuple(data["box"]))
kw = dict(B=float(data["B"]), B_hc=float(data["B_hc"]), threads=1)
xy, th, times = data["xy"], data["theta"], data["times"]
simulate_trajectories(lattice, xy, th, times, **kw)
out = {}
best, spent = np.inf, 0.0
while spent < float(data["min_s"]):
    start = time.process_time()
    simulate_trajectories(lattice, xy, th, [0.0, 1e-12], **kw)
    elapsed = time.process_time() - start
    best, spent = min(best, elapsed), spent + elapsed
out["fixed"] = best
for i, tol in enumerate(data["tols"]):
    best, spent = np.inf, 0.0
    while spent < float(data["min_s"]):
        start = time.process_time()
        traj = simulate_trajectories(lattice, xy, th, times, tol=float(tol), **kw)
        elapsed = time.process_time() - start
        best, spent = min(best, elapsed), spent + elapsed
    out[f"final{i}"] = np.c_[traj.x[:, -1], traj.y[:, -1]]
    out[f"seconds{i}"] = best
    out[f"steps{i}"] = traj.stats["steps"] + traj.stats["rejected"]
    out[f"events{i}"] = traj.stats["events"]
np.savez(sys.argv[3], **out)
"""


def _timed(run, min_seconds: float = MIN_SECONDS):
    """Result of ``run()`` and its best CPU time over repeats lasting >= min_seconds."""
    best, spent, result = np.inf, 0.0, None
    while spent < min_seconds or result is None:
        start = time.process_time()
        result = run()
        elapsed = time.process_time() - start
        best = min(best, elapsed)
        spent += elapsed
    return result, best


def _errors(final: np.ndarray, converged: np.ndarray) -> tuple[float, float]:
    distance = np.hypot(*(final - converged).T)
    return float(np.median(distance)), float(np.percentile(distance, 90))


def _run_base(base: Path, lattice, xy, theta, times, model: dict) -> list[dict] | None:
    """The baseline engine's front, or None when its checkout is missing."""
    if not (base / "simulate" / "_kernels.py").is_file():
        return None
    with tempfile.TemporaryDirectory() as folder:
        inputs, outputs = Path(folder) / "in.npz", Path(folder) / "out.npz"
        np.savez(
            inputs,
            centers=lattice.centers,
            box=np.asarray(lattice.box, float),
            b=-1.0 if lattice.b is None else lattice.b,
            B=model["B"],
            B_hc=100.0,
            xy=xy,
            theta=theta,
            times=times,
            tols=np.asarray(TOLERANCES),
            min_s=MIN_SECONDS,
        )
        env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
        subprocess.run(
            [sys.executable, "-c", _BASE_SCRIPT, str(base), str(inputs), str(outputs)],
            check=True,
            env=env,
        )
        data = np.load(outputs)
        rows = [
            {
                "tol": tol,
                "final": data[f"final{i}"],
                "seconds": float(data[f"seconds{i}"]),
                "attempts": int(data[f"steps{i}"]),
                "events": int(data[f"events{i}"]),
            }
            for i, tol in enumerate(TOLERANCES)
        ]
        for row in rows:
            row["fixed"] = float(data["fixed"])
        return rows


def compare(
    name: str, model: dict, n_particles: int, horizon: float, base: Path, warmup: float
) -> dict:
    params = SimParams(**model, box=50.0, n_particles=n_particles, t_max=horizon, dt_out=horizon)
    lattice, start_xy, start_theta, _ = realization_setup(params, 0)
    if warmup > 0:
        # Start from the stationary state: rollers dropped anywhere first rattle through
        # the transient of deep starts inside many discs, which long runs never see again.
        warm = simulate_trajectories(
            lattice, start_xy, start_theta, [0.0, warmup], B=params.B, threads=1, tol=1e-12
        )
        start_xy, start_theta = np.c_[warm.x[:, -1], warm.y[:, -1]], warm.theta[:, -1]
    times = params.output_times()
    work = n_particles * horizon

    def run(engine: str = "fast", **kwargs):
        return simulate_trajectories(
            lattice, start_xy, start_theta, times, B=params.B, engine=engine, threads=1, **kwargs
        )

    def final(traj):
        return np.c_[traj.x[:, -1], traj.y[:, -1]]

    run()  # compile outside the timings
    run("reference", dt_scale=100.0)
    converged = final(run(tol=1e-13))
    check = _errors(final(run(tol=1e-12)), converged)
    ref, ref_s = _timed(lambda: run("reference"), min_seconds=1.0)
    # the cost of a call that does no work (set-up, cell list, thread): in every timing
    _, fixed = _timed(
        lambda: simulate_trajectories(
            lattice, start_xy, start_theta, [0.0, 1e-12], B=params.B, threads=1
        )
    )
    new = []
    for tol in TOLERANCES:
        traj, seconds = _timed(lambda tol=tol: run(tol=tol))
        attempts = traj.stats["steps"] + traj.stats["rejected"]
        new.append(
            {
                "tol": tol,
                "final": final(traj),
                "seconds": seconds,
                "attempts": attempts,
                "events": traj.stats["events"],
                "fixed": fixed,
            }
        )
    old = _run_base(base, lattice, start_xy, start_theta, times, model)
    print(
        f"\n{name}: {n_particles} rollers x {horizon:g} l/v0 after {warmup:g} l/v0 of warm-up, "
        "box 50 l, one core (CPU time)"
    )
    print(f"  converged run (tol 1e-13) vs tol 1e-12: median |dr| = {check[0]:.1e} l")
    ref_err = _errors(final(ref), converged)
    print(
        f"  paper's Euler: {ref_s / work * 1e6:8.1f} us per roller per l/v0, median |dr| "
        f"{ref_err[0]:.1e}, 90% {ref_err[1]:.1e}"
    )
    fixed_note = f"this {fixed * 1e3:.2f} ms"
    if old is not None:
        fixed_note = f"base {old[0]['fixed'] * 1e3:.2f} ms, " + fixed_note
    print(f"  fixed cost of one call (no steps), included below: {fixed_note}")
    print("  engine     tol     us/roller/(l/v0)  median |dr|  90% |dr|  attempts/l  events/l")
    fronts = {"this": new} if old is None else {"base": old, "this": new}
    for label, front in fronts.items():
        for row in front:
            row["median"], row["p90"] = _errors(row["final"], converged)
            print(
                f"  {label:<6} {row['tol']:8.0e}  {row['seconds'] / work * 1e6:14.2f}"
                f"   {row['median']:10.1e}  {row['p90']:8.1e}  {row['attempts'] / work:9.1f}"
                f"  {row['events'] / work:8.1f}"
            )
    summary = {"setup": name, "paper_euler_us": ref_s / work * 1e6}
    if old is not None:
        print("  at equal accuracy (cheapest run of this engine as accurate as the baseline's):")
        ratios = []
        for row in old:
            match = _cheapest(new, row["median"], row["p90"])
            if match is None:
                print(f"    base tol {row['tol']:.0e}: no run of this engine is as accurate")
                continue
            ratio = row["seconds"] / match["seconds"]
            net = (row["seconds"] - row["fixed"]) / (match["seconds"] - match["fixed"])
            ratios.append((row["tol"], ratio))
            print(
                f"    base tol {row['tol']:.0e} ({row['seconds'] / work * 1e6:.2f} us): this tol "
                f"{match['tol']:.0e} ({match['seconds'] / work * 1e6:.2f} us) -> {ratio:.1f}x "
                f"({net:.1f}x net of the fixed cost)"
            )
        summary["ratios"] = ratios
    print("  at the paper's accuracy (cheapest run as accurate as its forward Euler):")
    for label, front in fronts.items():
        match = _cheapest(front, *ref_err)
        if match is None:
            print(f"    {label}: none")
            continue
        summary[f"{label}_at_paper_us"] = match["seconds"] / work * 1e6
        print(
            f"    {label}: tol {match['tol']:.0e}, {match['seconds'] / work * 1e6:.2f} us "
            f"({ref_s / match['seconds']:.0f}x the Euler scheme)"
        )
    if old is not None and "base_at_paper_us" in summary and "this_at_paper_us" in summary:
        ratio = summary["base_at_paper_us"] / summary["this_at_paper_us"]
        summary["ratio_at_paper"] = ratio
        print(f"  SPEED-UP over the baseline at the paper's accuracy: {ratio:.1f}x")
    default = {row["tol"]: row for row in new}[DEFAULT_TOL]
    if old is not None:
        base_default = {row["tol"]: row for row in old}[DEFAULT_TOL]
        ratio = base_default["seconds"] / default["seconds"]
        summary["ratio_at_default_tol"] = ratio
        print(
            f"  at the default tol {DEFAULT_TOL:.0e}: baseline / this = {ratio:.1f}x (errors: "
            f"base {base_default['median']:.1e}, this {default['median']:.1e})"
        )
    return summary


def _cheapest(front: list[dict], median: float, p90: float) -> dict | None:
    good = [row for row in front if row["median"] <= median and row["p90"] <= p90]
    return min(good, key=lambda row: row["seconds"]) if good else None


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


def _stationary_starts(model: dict, n_particles: int, warmup: float):
    """The set-up's lattice and the states after ``warmup`` l/v0 (as in :func:`compare`)."""
    params = SimParams(**model, box=50.0, n_particles=n_particles, t_max=1.0, dt_out=1.0)
    lattice, start_xy, start_theta, _ = realization_setup(params, 0)
    warm = simulate_trajectories(
        lattice, start_xy, start_theta, [0.0, warmup], B=params.B, threads=1, tol=1e-12
    )
    return lattice, np.c_[warm.x[:, -1], warm.y[:, -1]], warm.theta[:, -1]


def kernels_side_by_side(
    name: str, model: dict, n_particles: int, warmup: float, base: Path, horizon: float, reps: int
) -> None:
    """Both engines in this process, alternating, on the same starts: the kernels' CPU time
    per roller per l/v0 over ``horizon`` (minimum and median of ``reps``), with the
    baseline imported from its checkout (its top-level ``simulate`` and ``lattice``)."""
    lattice, xy, theta = _stationary_starts(model, n_particles, warmup)
    if str(base) not in sys.path:
        sys.path.insert(0, str(base))
    from lattice import Lattice as BaseLattice  # 14002d7's top-level packages
    from simulate import simulate_trajectories as base_simulate

    base_lattice = BaseLattice(
        centers=lattice.centers, l=lattice.l, b=lattice.b, box=tuple(lattice.box)
    )
    engines = {"base": (base_simulate, base_lattice), "this": (simulate_trajectories, lattice)}
    work = n_particles * horizon
    print(
        f"\n{name}: kernels side by side, {n_particles} rollers x {horizon:g} l/v0, {reps} repeats"
    )
    for tol in (1e-9, 1e-6, 1e-4):
        seconds: dict[str, list[float]] = {"base": [], "this": []}
        counts = {}
        for rep in range(reps + 1):
            order = ("base", "this") if rep % 2 == 0 else ("this", "base")
            for label in order:
                run, lat = engines[label]
                start = time.process_time()
                traj = run(lat, xy, theta, [0.0, horizon], B=model["B"], threads=1, tol=tol)
                if rep > 0:  # the first round compiles
                    seconds[label].append(time.process_time() - start)
                counts[label] = (traj.stats["steps"], traj.stats["events"])
        best = {k: min(v) / work * 1e6 for k, v in seconds.items()}
        median = {k: float(np.median(v)) / work * 1e6 for k, v in seconds.items()}
        same = "same" if counts["base"] == counts["this"] else "DIFFERENT"
        print(
            f"  tol {tol:.0e}: base {best['base']:.2f} / {median['base']:.2f} us, this "
            f"{best['this']:.2f} / {median['this']:.2f} us (min / median) -> "
            f"{best['base'] / best['this']:.2f}x / {median['base'] / median['this']:.2f}x; "
            f"steps and crossings {same}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=32)
    parser.add_argument("--horizon", type=float, default=5.0)
    parser.add_argument(
        "--warmup", type=float, default=30.0, help="l/v0 run before the timed horizon"
    )
    parser.add_argument("--setups", choices=sorted(GROUPS), default="all")
    parser.add_argument("--base", type=Path, default=Path("/work/base"))
    parser.add_argument("--json", type=Path, default=None, help="write the summary here")
    parser.add_argument("--no-study", action="store_true", help="skip the 2-core study")
    parser.add_argument("--full", action="store_true", help="run the paper study for real")
    parser.add_argument(
        "--kernels",
        type=float,
        default=None,
        metavar="HORIZON",
        help="instead: both kernels in this process, alternating, over HORIZON l/v0",
    )
    parser.add_argument("--repeats", type=int, default=9, help="with --kernels")
    args = parser.parse_args()
    if args.kernels is not None:
        for name in GROUPS[args.setups]:
            kernels_side_by_side(
                name,
                SETUPS[name],
                args.particles,
                args.warmup,
                args.base,
                args.kernels,
                args.repeats,
            )
        return
    summaries = [
        compare(name, SETUPS[name], args.particles, args.horizon, args.base, args.warmup)
        for name in GROUPS[args.setups]
    ]
    if args.json:
        args.json.write_text(json.dumps(summaries, indent=1))
    if not args.no_study:
        paper_study(args.full)


if __name__ == "__main__":
    main()
