"""Benchmark of tracking (issue 4): our detection and `rollers track` against trackpy.

Renders a movie at the reference scale (2048 x 2048 px at 1.15 um/px, ~200 rollers, posts
at rho pi b^2 = 0.45, 16-bit, SNR 10) and prints, side by side in one run:

1. detection on one core: frames/s of ``tracking.locate(engine="fast")`` and of
   ``trackpy.locate`` on the same frames and parameters, their ratio, and the fraction of
   trackpy's features matched by ours within 0.01 px;
2. the whole ``rollers track`` (2 worker processes) against ``trackpy.batch(processes=2)``
   + ``trackpy.link`` + ``filter_stubs`` on the same movie, frames/s and the implied hours
   for a 56,400-frame movie;
3. peak memory (RSS summed over the process tree, sampled every 20 ms) of
   ``rollers track`` on the movie and on one half as long, to show it does not grow with
   the length.

Run: ``.venv/bin/python benchmarks/bench_tracking.py [--frames 128] [--detect-frames 20]``.
``--accuracy SNR --size 320 --frames 240 --rollers 24 --seed 10`` prints instead the
issue's accuracy list (recall, precision, RMS against trackpy's and the Cramer-Rao bound,
trajectories as one track, v0, D_half, MSD raw and noise-corrected) on a movie of
simulated rollers (:func:`simulate.movie.simulated_motion`).
``--memory-only --bit-depth 8 --frames 1000`` measures only [3], on 8-bit movies of 4 MiB a
frame (1000 frames: a 4 GB TIFF, the issue's case) and half as long, with ``--minmass auto``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

MOVIE_FRAMES_5MIN = 56_400


def _render(
    path: Path, size: int, n_frames: int, n_rollers: int, seed: int, bit_depth: int = 16
) -> None:
    from rollers.simulate.movie import movie_lattice, render_movie, roller_motion

    pixel = 1.15
    field = (size * pixel, size * pixel)
    posts = movie_lattice(field, rho_pi_b2=0.45, seed=seed)
    motion = roller_motion(
        n_rollers, n_frames, fps=188.0, field_um=field, lattice=posts, seed=seed + 1
    )
    render_movie(
        motion,
        posts,
        path,
        pixel_size_um=pixel,
        fps=188.0,
        shape=(size, size),
        bit_depth=bit_depth,
        snr=10.0,
        seed=seed + 2,
        progress=False,
    )


def _peak_rss(command: list[str]) -> tuple[float, float, float]:
    """Run ``command``; return (wall seconds, peak RSS, peak PSS), MB summed over its tree.

    RSS counts the pages workers share with the forkserver once per process; PSS (the
    proportional set size) splits shared pages between their users, so its sum is the
    memory the tree really occupies.
    """
    peak = _peak_memory(command)
    return peak["seconds"], peak["Rss"], peak["Pss"]


def _rollup(pid: int) -> dict[str, float]:
    """Rss, Pss, Pss_Anon, Pss_File of one process in MB (/proc/PID/smaps_rollup)."""
    fields = {}
    with open(f"/proc/{pid}/smaps_rollup") as handle:
        for line in handle:
            name, _, rest = line.partition(":")
            if name in ("Rss", "Pss", "Pss_Anon", "Pss_File"):
                fields[name] = float(rest.split()[0]) / 1024
    return fields


def _peak_memory(command: list[str]) -> dict[str, float]:
    """Run ``command``; peak Rss, Pss, Pss_Anon, Pss_File (MB) summed over its process
    tree, sampled every 50 ms, and the wall time. Pss_Anon is the heap (the arrays);
    Pss_File the mapped libraries and files."""
    import psutil

    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    watched = psutil.Process(process.pid)
    peak = dict.fromkeys(("Rss", "Pss", "Pss_Anon", "Pss_File"), 0.0)
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            total = dict.fromkeys(peak, 0.0)
            try:
                for member in [watched, *watched.children(recursive=True)]:
                    for name, value in _rollup(member.pid).items():
                        total[name] += value
            except (OSError, psutil.Error):
                pass
            for name, value in total.items():
                peak[name] = max(peak[name], value)
            time.sleep(0.05)

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    _, stderr = process.communicate()
    done.set()
    thread.join()
    if process.returncode != 0:
        raise RuntimeError(f"{command} failed: {stderr.decode()[-2000:]}")
    return {**peak, "seconds": time.perf_counter() - start}


def _detection_one_core(path: Path, n_frames: int) -> dict:
    import cv2
    import trackpy
    from rollers.tracking import auto_minmass, locate, open_movie
    from scipy.spatial import cKDTree

    trackpy.quiet()
    cv2.setNumThreads(1)
    with open_movie(path) as movie:
        minmass = auto_minmass(movie, diameter=7)
        frames = [movie[k] for k in range(n_frames)]
    locate(frames[0], 7, minmass=minmass)  # compile and warm both engines
    trackpy.locate(frames[0], 7, minmass=minmass)
    start = time.perf_counter()
    ours = [locate(f, 7, minmass=minmass, engine="fast") for f in frames]
    t_fast = time.perf_counter() - start
    start = time.perf_counter()
    theirs = [trackpy.locate(f, 7, minmass=minmass) for f in frames]
    t_trackpy = time.perf_counter() - start
    matched = total = 0
    for a, b in zip(theirs, ours, strict=True):
        total += len(a)
        if len(a) and len(b):
            distance, _ = cKDTree(b[["y", "x"]].to_numpy()).query(a[["y", "x"]].to_numpy())
            matched += int(np.sum(distance < 0.01))
    return {
        "minmass": minmass,
        "fps_fast": n_frames / t_fast,
        "fps_trackpy": n_frames / t_trackpy,
        "agreement": matched / max(total, 1),
        "features_per_frame": total / n_frames,
    }


def _trackpy_batch(path: Path, minmass: float) -> float:
    """trackpy.batch(processes=2) + link + filter_stubs, timed (frames read by our reader)."""
    import trackpy
    from rollers.tracking import open_movie
    from rollers.tracking.link import default_search_range, expected_step_px

    trackpy.quiet()
    step = expected_step_px(240.0, 188.0, 1.15)
    start = time.perf_counter()
    with open_movie(path) as movie:
        features = trackpy.batch(movie, 7, minmass=minmass, processes=2)
    linked = trackpy.link(features, default_search_range(step, 3, None), memory=3)
    trackpy.filter_stubs(linked, 10)
    return time.perf_counter() - start


def _steady_detection(long_movie: Path, short_movie: Path, n_frames: int, minmass: float) -> float:
    """Frames/s of locate_frames on 2 processes with the pool start-up subtracted."""
    from rollers.tracking import locate_frames

    times = []
    for movie in (long_movie, short_movie):
        start = time.perf_counter()
        locate_frames(movie, diameter=7, minmass=minmass, processes=2, progress=False)
        times.append(time.perf_counter() - start)
    return (n_frames - n_frames // 2) / max(times[0] - times[1], 1e-9)


def _track_command(movie: Path, minmass: str) -> list[str]:
    rollers = str(Path(sys.executable).with_name("rollers"))
    return [
        rollers,
        "track",
        str(movie),
        "--pixel-size",
        "1.15",
        "--fps",
        "188",
        "--processes",
        "2",
        "--minmass",
        minmass,
        "--no-progress",
        "-o",
        str(movie.with_suffix(".parquet")),
    ]


def _memory_only(long_movie: Path, short_movie: Path, n_frames: int) -> None:
    """[3] alone: peak memory of `rollers track` (minmass auto) on both movies."""
    import pandas as pd

    print("\n[3] peak memory of `rollers track` (main + forkserver + 2 workers), minmass auto")
    peaks = []
    for movie, frames in ((long_movie, n_frames), (short_movie, n_frames // 2)):
        peak = _peak_memory(_track_command(movie, "auto"))
        seconds, rss, pss = peak["seconds"], peak["Rss"], peak["Pss"]
        tracks = pd.read_parquet(movie.with_suffix(".parquet"), columns=["particle"])
        peaks.append((rss, pss))
        print(
            f"    {movie.stat().st_size / 2**30:.2f} GiB TIFF ({frames} frames): "
            f"PSS {pss:6.0f} MB (anon {peak['Pss_Anon']:.0f}, file {peak['Pss_File']:.0f}), "
            f"RSS {rss:6.0f} MB, {seconds:6.0f} s, "
            f"{tracks['particle'].nunique()} tracks, {len(tracks)} positions",
            flush=True,
        )
    (rss_long, pss_long), (rss_short, pss_short) = peaks
    print(
        f"    growth for twice the length: PSS {pss_long - pss_short:+.0f} MB, "
        f"RSS {rss_long - rss_short:+.0f} MB"
    )
    print(f"\nload average after: {os.getloadavg()}")


def _accuracy(path: Path, size: int, n_frames: int, n_rollers: int, snr: float, seed: int):
    """Print the issue's accuracy list on a movie of simulated rollers (no timing)."""
    from rollers.simulate.movie import render_movie, simulated_motion
    from rollers.tracking import locate_frames, track_movie
    from rollers.tracking.evaluate import (
        detection_score,
        disc_localization_bound,
        trajectory_recovery,
    )

    from rollers import analysis

    pixel, fps, shape = 1.15, 188.0, (size, size)
    motion = simulated_motion(
        n_rollers, n_frames, fps=fps, field_um=size * pixel, pixel_size_um=pixel, seed=seed
    )
    truth = render_movie(
        motion.table,
        motion.posts,
        path,
        pixel_size_um=pixel,
        fps=fps,
        shape=shape,
        snr=snr,
        seed=seed + 2,
        progress=False,
    )
    tracks = track_movie(path, pixel, fps, processes=2, progress=False)
    minmass = tracks.attrs["params"]["detection"]["minmass"]
    print(
        f"simulated_motion {n_rollers} rollers, {size}^2 px, {n_frames} frames, SNR {snr:g}, "
        f"seed {seed}; auto minmass {minmass:.1f}"
    )
    frames = range(0, n_frames, 4)
    sub = truth.loc[truth["frame"] % 4 == 0]
    runs = {"fast": {}, "trackpy": {"engine": "trackpy"}, "fast+disc": {"refine": "disc"}}
    for name, options in runs.items():
        found = locate_frames(
            path, diameter=7, minmass=minmass, frames=frames, progress=False, **options
        )
        for label, resolvable in (("all", None), ("resolvable", 8.0)):
            score = detection_score(found, sub, shape, margin_px=4.0, resolvable_px=resolvable)
            print(
                f"  {name:9s} {label:10s} recall {score.recall:.4f} precision "
                f"{score.precision:.4f} RMS {score.rms_error_px:.4f} px/coord, "
                f"{score.rms_distance_px:.4f} px 2-D (n = {score.n_truth})"
            )
    bound = disc_localization_bound(snr)
    print(f"  Cramer-Rao bound {bound:.4f} px/coord, {bound * 2**0.5:.4f} px 2-D")
    for label, resolvable in (("all", None), ("resolvable", 8.0)):
        rec = trajectory_recovery(tracks, truth, shape, margin_px=4.0, resolvable_px=resolvable)
        print(f"  one track: {rec['recovered']}/{rec['n_trajectories']} stays ({label})")
    true_um = analysis.make_table(
        truth.assign(x=truth["x"] * pixel, y=truth["y"] * pixel)[["particle", "frame", "x", "y"]],
        length_unit="um",
        time_unit="s",
        dt=1 / fps,
    )
    tracked = analysis.make_table(
        tracks[["particle", "frame", "x", "y"]], length_unit="um", time_unit="s", dt=1 / fps
    )
    v = [analysis.typical_speed(t, lag_frames=4) for t in (true_um, tracked)]
    d = [
        analysis.angular_diffusivity(t, n_bootstrap=0, lag_frames=4).D_half
        for t in (true_um, tracked)
    ]
    d1 = [
        analysis.angular_diffusivity(t, n_bootstrap=0, lag_frames=1).D_half
        for t in (true_um, tracked)
    ]
    print(
        f"  v0 {v[1] / v[0] - 1:+.4f}, D_half {d[1] / d[0] - 1:+.4f} (4-frame velocities; "
        f"{d1[1] / d1[0] - 1:+.4f} from 1-frame velocities)"
    )
    sigma = analysis.localization_error(tracked)
    max_lag = n_frames // 10
    lags = np.arange(1, max_lag + 1)
    true_msd = analysis.msd(true_um, max_lag_frames=max_lag).set_index("lag_frames")["msd"]
    for label, error in (("raw", None), ("minus 4 sigma^2", sigma)):
        got = analysis.msd(tracked, max_lag_frames=max_lag, localization_error=error)
        ratio = got.set_index("lag_frames")["msd"].loc[lags].to_numpy() / true_msd.loc[lags]
        worst = int(np.argmax(np.abs(ratio.to_numpy() - 1)))
        print(
            f"  MSD {label:15s}: lag 1 {ratio.iloc[0] - 1:+.4f}, worst {ratio.iloc[worst] - 1:+.4f}"
            f" at lag {lags[worst]} (lags 1-{max_lag})"
        )
    print(f"  localization_error (from the tracks) {sigma / pixel:.4f} px")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--rollers", type=int, default=200)
    parser.add_argument("--frames", type=int, default=128, help="frames of the main movie")
    parser.add_argument("--detect-frames", type=int, default=20)
    parser.add_argument("--workdir", default=None)
    parser.add_argument("--reuse", action="store_true", help="keep movies already in workdir")
    parser.add_argument("--bit-depth", type=int, default=16, choices=(8, 12, 16))
    parser.add_argument(
        "--memory-only", action="store_true", help="only [3]: peak memory, long and half movie"
    )
    parser.add_argument(
        "--accuracy",
        type=float,
        default=None,
        metavar="SNR",
        help="no timing: the issue's accuracy list on simulated rollers at this SNR "
        "(use with --size, --frames, --rollers, --seed)",
    )
    parser.add_argument("--seed", type=int, default=10)
    args = parser.parse_args()
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix="bench_tracking_"))
    workdir.mkdir(parents=True, exist_ok=True)
    if args.accuracy is not None:
        movie = workdir / "accuracy.tif"
        _accuracy(movie, args.size, args.frames, args.rollers, args.accuracy, args.seed)
        movie.unlink()
        return
    long_movie = workdir / "long.tif"
    short_movie = workdir / "short.tif"
    print(f"load average before: {os.getloadavg()}", flush=True)
    start = time.perf_counter()
    for movie, n_frames in ((long_movie, args.frames), (short_movie, args.frames // 2)):
        if not (args.reuse and movie.exists()):
            _render(movie, args.size, n_frames, args.rollers, seed=1, bit_depth=args.bit_depth)
    print(
        f"rendered {args.frames} + {args.frames // 2} frames of {args.size}^2 px in "
        f"{time.perf_counter() - start:.0f} s: {long_movie.stat().st_size / 2**30:.2f} GiB "
        f"and {short_movie.stat().st_size / 2**30:.2f} GiB",
        flush=True,
    )

    if args.memory_only:
        _memory_only(long_movie, short_movie, args.frames)
        return
    det = _detection_one_core(long_movie, args.detect_frames)
    ratio = det["fps_fast"] / det["fps_trackpy"]
    print(
        f"\n[1] detection, one core, {args.detect_frames} frames, diameter 7, minmass "
        f"{det['minmass']:.1f} ({det['features_per_frame']:.0f} features/frame)"
    )
    print(f"    fast engine     : {det['fps_fast']:7.2f} frames/s")
    print(f"    trackpy.locate  : {det['fps_trackpy']:7.2f} frames/s")
    print(f"    ratio           : {ratio:7.1f} x   (goal >= 10 x)")
    print(
        f"    agreement       : {100 * det['agreement']:.3f} % of trackpy's features within "
        "0.01 px (goal >= 99.5 %)",
        flush=True,
    )

    rollers = str(Path(sys.executable).with_name("rollers"))
    command = [
        rollers,
        "track",
        "",
        "--pixel-size",
        "1.15",
        "--fps",
        "188",
        "--processes",
        "2",
        "--minmass",
        f"{det['minmass']}",
        "--no-progress",
        "-o",
        "",
    ]

    def track(movie: Path) -> tuple[float, float, float]:
        command[2], command[-1] = str(movie), str(movie.with_suffix(".parquet"))
        return _peak_rss(command)

    t_ours, peak_long, pss_long = track(long_movie)
    t_theirs = _trackpy_batch(long_movie, det["minmass"])
    fps_ours, fps_theirs = args.frames / t_ours, args.frames / t_theirs
    print(f"\n[2] whole tracking, 2 processes, {args.frames} frames (wall clock, incl. start-up)")
    print(
        f"    rollers track               : {fps_ours:6.2f} frames/s -> "
        f"{MOVIE_FRAMES_5MIN / fps_ours / 3600:6.2f} h for {MOVIE_FRAMES_5MIN} frames"
    )
    print(
        f"    trackpy.batch(2) + link     : {fps_theirs:6.2f} frames/s -> "
        f"{MOVIE_FRAMES_5MIN / fps_theirs / 3600:6.2f} h for {MOVIE_FRAMES_5MIN} frames"
    )
    print(f"    ratio                       : {fps_ours / fps_theirs:6.1f} x", flush=True)

    steady = _steady_detection(long_movie, short_movie, args.frames, det["minmass"])
    print(
        f"    locate_frames(processes=2), start-up excluded (long minus short movie, back to "
        f"back): {steady:6.2f} frames/s -> {MOVIE_FRAMES_5MIN / steady / 3600:6.2f} h"
    )
    _, peak_short, pss_short = track(short_movie)
    print("\n[3] peak memory of `rollers track` (main + forkserver + 2 workers)")
    for label, size, rss, pss in (
        (f"{args.frames} frames", long_movie.stat().st_size, peak_long, pss_long),
        (f"{args.frames // 2} frames", short_movie.stat().st_size, peak_short, pss_short),
    ):
        print(f"    {size / 2**30:.2f} GiB TIFF ({label}): PSS {pss:6.0f} MB, RSS {rss:6.0f} MB")
    print(
        f"    growth for twice the length: PSS {pss_long - pss_short:+.0f} MB, "
        f"RSS {peak_long - peak_short:+.0f} MB"
    )
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
