"""Running the model: ensembles as trajectory tables, and trajectories from given starts.

:func:`simulate` is the entry point (parameters -> trajectory table);
:func:`simulate_trajectories` is the lower level (a lattice and start states -> arrays),
used for controlled set-ups (single obstacle, channels, tilings, benchmarks).
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
import pandas as pd
from rollers.analysis.table import make_table
from rollers.lattice import Lattice, poisson_lattice
from rollers.lattice.neighbors import build_cells
from rollers.simulate import _kernels
from rollers.simulate.multitau import DEFAULT_POINTS, TimeAveragedMSD, new_correlator
from rollers.simulate.params import ENGINES, SimParams
from scipy.spatial import cKDTree
from tqdm.auto import tqdm

from rollers.core import InputError, __version__


@dataclass
class Trajectories:
    """Output of :func:`simulate_trajectories`, in reduced units (l, l/v0).

    Attributes
    ----------
    t : ndarray, shape (n_times,)
    x, y, theta : ndarray, shape (n_particles, n_times)
        Unwrapped positions and the heading (radians, continuous, not folded).
    stats : dict
        Work done: ``steps`` (accepted integration steps), ``rejected``, ``events``
        (boundary crossings and disc entries), ``flights`` (exact straight flights),
        ``seconds`` (wall time of the kernel).
    msd : TimeAveragedMSD or None
        The time-origin-averaged MSD accumulated while running (``msd_dt`` given), in the
        lattice's length unit squared.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)
    msd: TimeAveragedMSD | None = None


def simulate_trajectories(
    lattice: Lattice,
    start_xy: np.ndarray,
    start_theta: np.ndarray,
    times: np.ndarray,
    *,
    B: float,
    B_hc: float = 100.0,
    D: float = 0.0,
    engine: str = "fast",
    seed: int | np.random.SeedSequence = 0,
    tol: float = 1e-9,
    noise_dt: float = 0.01,
    dt_scale: float = 1.0,
    progress: bool = False,
    threads: int | None = None,
    msd_dt: float | None = None,
    msd_points: int = DEFAULT_POINTS,
) -> Trajectories:
    """Integrate paper eqs. 1-2 for rollers started at given states among given obstacles.

    Parameters
    ----------
    lattice : Lattice
        Periodic obstacle set; lengths are divided by ``lattice.l`` (reduced units), the
        hard core is ``lattice.b``. Box sides must be at least 4 l.
    start_xy : array, shape (n, 2)
        Start positions in the lattice's length unit (any real values, unwrapped).
    start_theta : array, shape (n,)
        Start headings, radians.
    times : array, shape (n_times,)
        Increasing output times in ``l / v0``, the first >= 0 (the state at ``t = 0`` is
        the start state).
    B, B_hc, D : float
        Torque strengths ``B l/v0`` and ``B_hc l/v0``; rotational diffusivity ``D l/v0``.
    engine : {"fast", "reference"}
        See :mod:`simulate._kernels`.
    seed : int or SeedSequence
        Noise streams (one per particle, independent of the thread count).
    tol : float
        Fast engine: absolute local error tolerance per step.
    noise_dt : float
        Fast engine: grid of the Gaussian heading increments when ``D > 0``.
    dt_scale : float
        Reference engine: multiplier of the paper's time step.
    progress : bool
        Show a tqdm bar (output points written, over all particles).
    threads : int, optional
        numba threads (default: all cores).
    msd_dt : float, optional
        Also accumulate the time-origin-averaged MSD (:mod:`simulate.multitau`) from
        positions sampled every ``msd_dt`` (l/v0) up to ``times[-1]``, in memory
        ~ ``msd_points`` x log2(duration / msd_dt) per roller.
    msd_points : int
        Positions kept per level of the multiple-tau correlator (even, >= 4).

    Returns
    -------
    Trajectories
    """
    if engine not in ENGINES:
        raise InputError(f"engine must be one of {list(ENGINES)}, got {engine!r}")
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise InputError(f"threads must be a positive integer, got {threads!r}")
    if lattice.box is None:
        raise InputError("the simulator needs a periodic lattice (a box, not a window)")
    scale = 1.0 / lattice.l
    lx, ly = lattice.box[0] * scale, lattice.box[1] * scale
    if min(lx, ly) < 4.0:
        raise InputError(f"box sides must be >= 4 l for the neighbour search, got {lx:g}, {ly:g}")
    start = np.ascontiguousarray(np.asarray(start_xy, dtype=np.float64).reshape(-1, 2) * scale)
    heading = np.ascontiguousarray(np.asarray(start_theta, dtype=np.float64).reshape(-1))
    if heading.shape[0] != start.shape[0]:
        raise InputError(f"{start.shape[0]} start positions but {heading.shape[0]} headings")
    times = np.ascontiguousarray(np.asarray(times, dtype=np.float64).reshape(-1))
    if times.size == 0 or times[0] < 0 or (np.diff(times) <= 0).any():
        raise InputError("output times must be non-empty, >= 0 and strictly increasing")
    b = 0.0 if lattice.b is None else lattice.b * scale
    centers = _fold(lattice.centers * scale, lx, ly)
    nx, ny, cstart, cobst = build_cells(centers, lx, ly, 1.0)
    occupancy = int(np.diff(cstart).max()) if centers.shape[0] else 0
    cap = max(8, min(centers.shape[0], occupancy * 25) + 8)
    n_p = start.shape[0]
    starts = _kernels.Starts(
        start[:, 0].copy(), start[:, 1].copy(), heading, _rng_states(seed, n_p)
    )
    obstacles = _kernels.Obstacles(centers, lx, ly, nx, ny, cstart, cobst)
    model = _kernels.Model(float(B), float(B_hc), b, float(D))
    correlator = new_correlator(n_p, msd_dt, float(times[-1]), int(msd_points))
    output = _kernels.Output(
        times,
        np.zeros((n_p, times.shape[0], 3)),
        np.zeros(n_p, dtype=np.int64),
        np.zeros((n_p, 4), dtype=np.int64),
    )
    serial = threads == 1  # one core: skip the thread pool (and its spin-waits) entirely
    if engine == "fast":
        kernel = _kernels.run_fast_serial if serial else _kernels.run_fast
        control = _kernels.FastControl(float(tol), float(noise_dt), cap)
    else:
        kernel = _kernels.run_reference_serial if serial else _kernels.run_reference
        control = _kernels.ReferenceControl(float(dt_scale), cap)
    seconds = _run_with_progress(
        kernel,
        (starts, obstacles, model, control, output, correlator),
        output.written,
        n_p * times.shape[0],
        progress,
        threads,
    )
    counters, out = output.stats, output.states
    stats = {
        "steps": int(counters[:, 0].sum()),
        "rejected": int(counters[:, 1].sum()),
        "events": int(counters[:, 2].sum()),
        "flights": int(counters[:, 3].sum()),
        "seconds": seconds,
    }
    msd = None if msd_dt is None else TimeAveragedMSD.from_correlator(correlator, 1.0 / scale)
    return Trajectories(
        t=times,
        x=out[:, :, 0] / scale,
        y=out[:, :, 1] / scale,
        theta=out[:, :, 2],
        stats=stats,
        msd=msd,
    )


@dataclass(frozen=True)
class Ensemble:
    """Output of :func:`simulate_ensemble`: the trajectory table and, when
    ``params.msd_dt`` is set, the time-origin-averaged MSD of every roller (groups = the
    disorder realisations), both in reduced units (l, l/v0)."""

    table: pd.DataFrame
    msd: TimeAveragedMSD | None


def simulate(
    params: SimParams, engine: str = "fast", progress: bool = True, threads: int | None = None
) -> pd.DataFrame:
    """Simulate an ensemble of rollers among Poisson posts (paper section "Numerical
    simulations") and return its trajectory table.

    Parameters
    ----------
    params : SimParams
        Model, ensemble, sampling and seed (reduced units: length l, time l/v0).
    engine : {"fast", "reference"}
        Integration engine (see :mod:`simulate._kernels`); "fast" is the default.
    progress : bool
        Show a tqdm progress bar.
    threads : int, optional
        numba threads (default: all cores).

    Returns
    -------
    DataFrame
        Trajectory table (:func:`analysis.make_table`): ``particle``, ``frame``, ``x``,
        ``y`` (unwrapped, in l), ``t`` (l/v0), ``theta`` (rad, continuous) and
        ``realization``; ``attrs["params"]`` holds ``params.to_dict()`` plus ``engine``, so
        ``simulate(SimParams.from_dict(p), engine=p["engine"])`` remakes it.

    Notes
    -----
    Realisation ``r`` draws its obstacles, starts and noise from child ``r`` of
    ``numpy.random.SeedSequence(seed)``; particle labels are ``r * n_particles + i``.
    """
    return simulate_ensemble(params, engine, progress, threads).table


def simulate_ensemble(
    params: SimParams, engine: str = "fast", progress: bool = True, threads: int | None = None
) -> Ensemble:
    """:func:`simulate`, also returning the time-origin-averaged MSD accumulated in the
    engine when ``params.msd_dt`` is set (:mod:`simulate.multitau`).

    The same runs give both estimators: the table's log- or uniformly sampled positions
    (:func:`analysis.msd_from_origin`) and the correlator's average over time origins.
    """
    if not isinstance(params, SimParams):
        raise InputError(f"params must be a SimParams, got {type(params).__name__}")
    if engine not in ENGINES:
        raise InputError(f"engine must be one of {list(ENGINES)}, got {engine!r}")
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise InputError(f"threads must be a positive integer, got {threads!r}")
    check_memory(params)
    times = params.output_times()
    frames, averages = [], []
    bar = tqdm(
        total=params.n_realizations,
        desc="realisations",
        unit="real",
        disable=not progress or params.n_realizations == 1,
    )
    for realization in range(params.n_realizations):
        lattice, start_xy, start_theta, noise_seed = realization_setup(params, realization)
        traj = simulate_trajectories(
            lattice,
            start_xy,
            start_theta,
            times,
            B=params.B,
            B_hc=params.B_hc,
            D=params.D,
            engine=engine,
            seed=noise_seed,
            tol=params.tol,
            noise_dt=params.noise_dt,
            dt_scale=params.dt_scale,
            progress=progress and params.n_realizations == 1,
            threads=threads,
            msd_dt=params.msd_dt,
            msd_points=params.msd_points,
        )
        frames.append(_frame(traj, realization, params.n_particles))
        if traj.msd is not None:
            groups = np.full(params.n_particles, realization, dtype=np.int64)
            averages.append(dataclasses.replace(traj.msd, groups=groups))
        bar.update(1)
    bar.close()
    data = pd.concat(frames, ignore_index=True)
    table = make_table(
        data,
        length_unit="l",
        time_unit="l/v0",
        dt=params.dt_out if params.uniform else params.log_t_min,
        uniform=params.uniform,
        source="simulate",
        params={**params.to_dict(), "engine": engine, "version": __version__},
    )
    return Ensemble(table, TimeAveragedMSD.concat(averages) if averages else None)


# Bytes per output row (particle, frame, x, y, t, theta, realization and the copies made
# while the table is assembled) and per obstacle (centres, cell lists).
_BYTES_PER_ROW = 120
_BYTES_PER_OBSTACLE = 64


def check_memory(params: SimParams, memory_bytes: int | None = None) -> None:
    """Refuse, before any work, a run whose table or obstacles cannot fit in memory.

    Parameters
    ----------
    params : SimParams
    memory_bytes : int, optional
        Memory available (default: this machine's physical memory); half of it may be used.

    Raises
    ------
    InputError
        Naming the sizes and what to lower.
    """
    if memory_bytes is None:
        try:
            memory_bytes = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (ValueError, OSError, AttributeError):
            return
    budget = memory_bytes / 2
    rows = params.n_particles * params.n_realizations * params.n_output_times()
    if rows * _BYTES_PER_ROW > budget:
        raise InputError(
            f"the table would hold {rows:.3g} rows ({params.n_particles} particles x "
            f"{params.n_realizations} realisation(s) x {params.n_output_times():.3g} times, "
            f"~{rows * _BYTES_PER_ROW / 2**30:.3g} GiB) and this machine has "
            f"{memory_bytes / 2**30:.3g} GiB: lower n_particles or t_max, raise dt_out, or "
            "use points_per_decade"
        )
    obstacles = params.n_obstacles()
    if obstacles * _BYTES_PER_OBSTACLE > budget:
        raise InputError(
            f"box {params.box:g} l at rho pi l^2 = {params.rho_pi_l2:g} holds {obstacles:.3g} "
            f"obstacles (~{obstacles * _BYTES_PER_OBSTACLE / 2**30:.3g} GiB) and this machine "
            f"has {memory_bytes / 2**30:.3g} GiB: use a smaller box"
        )


def realization_setup(
    params: SimParams, realization: int
) -> tuple[Lattice, np.ndarray, np.ndarray, np.random.SeedSequence]:
    """Obstacles, start positions, start headings and noise seed of one realisation.

    What :func:`simulate` uses for realisation ``realization`` (child ``realization`` of
    ``SeedSequence(params.seed)``), so the lattice behind any simulated table can be
    rebuilt, e.g. to draw it or to render a movie.

    Returns
    -------
    lattice : Lattice
        Poisson posts at ``params.rho_pi_l2`` in the periodic box (reduced units, l = 1).
    start_xy : ndarray, shape (n_particles, 2)
    start_theta : ndarray, shape (n_particles,)
    noise_seed : SeedSequence
    """
    if not 0 <= int(realization) < params.n_realizations:
        raise InputError(
            f"realization must be in [0, {params.n_realizations}), got {realization!r}"
        )
    child = np.random.SeedSequence(params.seed, spawn_key=(int(realization),))
    lattice_seed, start_seed, noise_seed = child.spawn(3)
    lattice = poisson_lattice(
        rho_pi_l2=params.rho_pi_l2,
        box=params.box,
        l=1.0,
        b=params.b,
        seed=np.random.default_rng(lattice_seed),
    )
    lattice = Lattice(
        centers=lattice.centers,
        l=1.0,
        b=params.b,
        box=lattice.box,
        length_unit="l",
        meta={**lattice.meta, "seed": params.seed, "realization": int(realization)},
    )
    start_xy, start_theta = initial_states(
        lattice, params.n_particles, params.placement, np.random.default_rng(start_seed)
    )
    return lattice, start_xy, start_theta, noise_seed


def initial_states(
    lattice: Lattice, n: int, placement: str, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Uniform start positions and headings.

    ``placement="outside"`` rejects positions inside any hard core (radius ``b``), or
    inside any interaction disc (radius ``l``) when the lattice has no hard core;
    ``"anywhere"`` keeps every position. Headings are uniform on [0, 2 pi).
    """
    lx, ly = lattice.box  # type: ignore[misc]
    if placement == "anywhere" or lattice.n == 0:
        xy = rng.random((n, 2)) * [lx, ly]
        return xy, rng.random(n) * 2 * math.pi
    if placement != "outside":
        raise InputError(f"placement must be 'outside' or 'anywhere', got {placement!r}")
    radius = lattice.l if lattice.b is None else lattice.b
    tree = cKDTree(np.mod(lattice.centers, [lx, ly]), boxsize=[lx, ly])
    free = math.exp(-lattice.rho * math.pi * radius**2)
    kept: list[np.ndarray] = []
    n_kept = 0
    for _ in range(10_000):
        batch = rng.random((max(64, int(2 * (n - n_kept) / max(free, 1e-6))), 2)) * [lx, ly]
        distance, _ = tree.query(batch, k=1)
        good = batch[distance > radius]
        kept.append(good)
        n_kept += good.shape[0]
        if n_kept >= n:
            break
    else:
        raise InputError("could not place rollers outside the obstacles; use 'anywhere'")
    xy = np.concatenate(kept)[:n]
    return xy, rng.random(n) * 2 * math.pi


def _frame(traj: Trajectories, realization: int, n_particles: int) -> pd.DataFrame:
    n_p, n_t = traj.x.shape
    return pd.DataFrame(
        {
            "particle": np.repeat(np.arange(n_p) + realization * n_particles, n_t),
            "frame": np.tile(np.arange(n_t), n_p),
            "x": traj.x.reshape(-1),
            "y": traj.y.reshape(-1),
            "t": np.tile(traj.t, n_p),
            "theta": traj.theta.reshape(-1),
            "realization": np.full(n_p * n_t, realization, dtype=np.int64),
        }
    )


def _fold(points: np.ndarray, lx: float, ly: float) -> np.ndarray:
    """Points folded into [0, lx) x [0, ly) (``np.mod``'s result, ~10x faster than it)."""
    box = np.array([lx, ly])
    folded = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    folded = folded - np.floor(folded / box) * box
    # rounding can land a tiny negative coordinate on the far side itself
    folded[folded >= box] = 0.0
    folded[folded < 0.0] = 0.0
    return folded


def _rng_states(seed: int | np.random.SeedSequence, n: int) -> np.ndarray:
    sequence = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return sequence.generate_state(max(n, 1), dtype=np.uint64)[:n].reshape(n, 1).copy()


def _run_with_progress(kernel, args, written, total, progress, threads) -> float:
    """Run a nogil numba kernel in a worker thread while the main thread shows progress."""
    failure: list[BaseException] = []

    def work() -> None:
        try:
            if threads is not None and threads > 1:
                numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
            kernel(*args)
        except BaseException as error:  # re-raised in the caller's thread
            failure.append(error)

    start = time.perf_counter()
    # A thread even without a bar: the main thread stays in Python, so Ctrl-C interrupts
    # at once instead of when the nogil kernel returns (bars are drawn on terminals only).
    worker = threading.Thread(target=work, daemon=True)
    bar = tqdm(total=total, desc="simulate", unit="pt", unit_scale=True, disable=not progress)
    with bar:
        worker.start()
        while worker.is_alive():
            worker.join(0.25)
            bar.update(int(written.sum()) - bar.n)
        bar.update(int(written.sum()) - bar.n)
    if failure:
        raise failure[0]
    return time.perf_counter() - start


def to_physical_units(table: pd.DataFrame, l_um: float, v0_um_s: float) -> pd.DataFrame:
    """Convert a simulated table from reduced units (l, l/v0) to micrometres and seconds.

    Positions are multiplied by ``l_um`` and times by ``l_um / v0_um_s``; ``theta`` is
    unchanged. ``l_um`` and ``v0_um_s`` join ``attrs["params"]`` so the conversion is
    recorded (the experiment of docs/design.md: l ~ 20 um, v0 ~ 225-250 um/s).
    """
    from rollers.core import check_positive

    l_um = check_positive("l_um (interaction range in um)", l_um)
    v0_um_s = check_positive("v0_um_s (roller speed in um/s)", v0_um_s)
    if table.attrs.get("length_unit") != "l" or table.attrs.get("time_unit") != "l/v0":
        raise InputError("to_physical_units needs a table in reduced units (l, l/v0)")
    time_s = l_um / v0_um_s
    data = table.copy()
    data["x"] = data["x"] * l_um
    data["y"] = data["y"] * l_um
    if "t" in data:
        data["t"] = data["t"] * time_s
    return make_table(
        data,
        length_unit="um",
        time_unit="s",
        dt=float(table.attrs["dt"]) * time_s,
        uniform=bool(table.attrs["uniform"]),
        source=table.attrs.get("source"),
        params={**table.attrs.get("params", {}), "l_um": l_um, "v0_um_s": v0_um_s},
    )
