"""MSD + VACF over all lags (analysis) against trackpy.emsd over 1000 lags, same table.

The issue-2 benchmark: 100 trajectories of 56,400 frames (one 5-minute movie at 188 fps),
persistent constant-speed rollers in um and s. Two tables are timed, each by both codes:

* gap-free: every trajectory complete. trackpy takes its FFT path (``_msd_fft``).
* gapped: the same table with 1% of the detections deleted at random, as tracking
  leaves them. trackpy then takes its per-lag loop (``_msd_gaps``).

"ours" is ``analysis.msd_vacf``: the MSD *and* the heading autocorrelation at every lag
(0 .. 56,399), gap-aware, pair-weighted over all origins and trajectories. "trackpy" is
``trackpy.emsd(table, mpp=1, fps=188, max_lagtime=1000)``: the MSD alone at lags 1..1000.
Times are wall clock, best of ``--repeat`` runs (trackpy's gapped run once unless asked);
our peak memory is the peak of the Python-traced allocations (numpy's included,
tracemalloc) during one more call, and the process's maximum resident set is printed at
the end. The two MSDs
are compared at the common lags. Run: ``python benchmarks/bench_msd.py``.
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys
import time
import tracemalloc
import warnings

import numpy as np
import pandas as pd
from rollers.analysis import make_table, msd_vacf
from rollers.analysis._lagsums import fft_workers
from rollers.analysis.theory import walkers

FPS = 188.0


def build_table(n_particles: int, n_frames: int, seed: int = 0) -> pd.DataFrame:
    """Persistent rollers: v0 = 240 um/s, D = 1.5 1/s, 188 fps, no gaps."""
    x, y, _ = walkers(
        n_particles,
        n_frames - 1,
        step=240.0 / FPS,
        D=1.5,
        dt=1 / FPS,
        seed=seed,
        start_box=2400.0,
    )
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(n_particles), n_frames),
            "frame": np.tile(np.arange(n_frames), n_particles),
            "x": x.ravel(),
            "y": y.ravel(),
        }
    )
    return make_table(raw, length_unit="um", time_unit="s", dt=1 / FPS, fps=FPS)


def drop(table: pd.DataFrame, fraction: float, seed: int = 1) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    cut = table[rng.random(len(table)) >= fraction].reset_index(drop=True)
    cut.attrs = dict(table.attrs)
    return cut


def timed(func, repeat: int, memory: bool = True):
    """Best wall time of ``repeat`` calls, the peak traced memory of one more, its result.

    The memory is traced in a separate call: tracing slows down allocation-heavy code.
    """
    best = np.inf
    result = None
    for _ in range(repeat):
        gc.collect()
        start = time.perf_counter()
        result = func()
        best = min(best, time.perf_counter() - start)
    peak = None
    if memory:
        gc.collect()
        tracemalloc.start()
        func()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return best, peak, result


def run_trackpy(table: pd.DataFrame, max_lagtime: int):
    import trackpy

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return trackpy.emsd(
            table[["particle", "frame", "x", "y"]], mpp=1.0, fps=FPS, max_lagtime=max_lagtime
        )


def scenario(name, table, args, trackpy_subset=None):
    n_particles = table["particle"].nunique()
    print(
        f"\n== {name}: {n_particles} trajectories, {len(table):,} rows, "
        f"{int(table['frame'].max()) + 1:,} frames =="
    )
    ours_t, ours_mem, (m, v) = timed(lambda: msd_vacf(table), args.repeat)
    print(
        f"ours    msd_vacf, all {len(m):,} MSD lags + {len(v):,} VACF lags: "
        f"{ours_t:8.3f} s   peak traced memory {ours_mem / 2**20:7.1f} MiB"
    )
    single_t, _, _ = timed(lambda: msd_vacf(table, precision="single"), args.repeat, False)
    print(f"ours    the same with the VACF transforms in single precision: {single_t:8.3f} s")
    if args.no_trackpy:
        return None
    if trackpy_subset is not None and trackpy_subset < n_particles:
        sub = table[table["particle"] < trackpy_subset]
        tp_t, _, tp = timed(lambda: run_trackpy(sub, args.max_lagtime), 1, False)
        scaled = tp_t * n_particles / trackpy_subset
        print(
            f"trackpy emsd, lags 1..{args.max_lagtime}, MEASURED ON {trackpy_subset} of "
            f"{n_particles} trajectories: {tp_t:8.3f} s; scaled linearly to all "
            f"{n_particles}: {scaled:8.3f} s (estimate)"
        )
        tp_t = scaled
        ours_sub = msd_vacf(sub, max_lag_frames=args.max_lagtime)[0]
    else:
        repeat = args.repeat if name.startswith("gap-free") else args.repeat_gapped
        tp_t, _, tp = timed(lambda: run_trackpy(table, args.max_lagtime), repeat, False)
        print(f"trackpy emsd, lags 1..{args.max_lagtime}: {tp_t:8.3f} s")
        ours_sub = m
    ours_at = ours_sub.set_index("lag_frames").loc[np.arange(1, args.max_lagtime + 1), "msd"]
    rel = np.max(np.abs(ours_at.to_numpy() / tp.to_numpy() - 1))
    ratio = tp_t / ours_t
    goal = "meets" if ratio >= 20 else "MISSES"
    print(
        f"ratio trackpy / ours = {ratio:6.1f}x ({goal} the 20x goal); single-precision "
        f"VACF: {tp_t / single_t:6.1f}x"
    )
    print(
        f"max relative MSD difference at lags 1..{args.max_lagtime}: {rel:.1e}"
        + (
            ""
            if name.startswith("gap-free")
            else " (trackpy weights each trajectory by its effective number of independent "
            "measurements, not by its pairs: with gaps the two averages differ)"
        )
    )
    return ratio


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--particles", type=int, default=100)
    parser.add_argument("--frames", type=int, default=56_400)
    parser.add_argument("--max-lagtime", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3, help="best of N (default 3)")
    parser.add_argument(
        "--repeat-gapped",
        type=int,
        default=1,
        help="best of N for trackpy on the gapped table (default 1)",
    )
    parser.add_argument("--gap-fraction", type=float, default=0.01)
    parser.add_argument(
        "--trackpy-subset",
        type=int,
        default=None,
        help="time trackpy on the gapped table for this many trajectories "
        "only and scale (stated in the output)",
    )
    parser.add_argument("--no-gaps", action="store_true", help="skip the gapped table")
    parser.add_argument("--no-trackpy", action="store_true")
    args = parser.parse_args(argv)
    print(
        f"python {sys.version.split()[0]}, numpy {np.__version__}, "
        f"scipy.fft workers {fft_workers()}"
    )
    table = build_table(args.particles, args.frames)
    small = build_table(4, 2000)  # warm up both codes (imports, FFT plans)
    msd_vacf(small)
    if not args.no_trackpy:
        run_trackpy(small, 100)
        run_trackpy(drop(small, args.gap_fraction), 100)
    scenario("gap-free table", table, args)
    if not args.no_gaps:
        gapped = drop(table, args.gap_fraction)
        scenario(
            f"gapped table ({args.gap_fraction:.0%} of detections deleted)",
            gapped,
            args,
            args.trackpy_subset,
        )
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10
    print(
        f"\nprocess peak resident memory (everything above, tables included): "
        f"{peak_rss:,.0f} MiB (goal < 2048 MiB)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
