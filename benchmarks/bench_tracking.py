"""Benchmark of tracking (issues 4, 17): detection per core and `rollers track` against trackpy.

Every engine is held to ``--threads`` (default 1): OMP/MKL/OpenBLAS/numexpr and
``NUMBA_NUM_THREADS`` are set before numpy and numba load, ``cv2.setNumThreads``, and
scipy.fft workers. Prints, side by side in one run:

1. detection per core on frames drawn here (not by the project's renderer): 2048^2 px,
   Gaussian blobs of sigma 1 px on a background gradient with Poisson and read noise, 200
   (sparse) and 1500 (dense) per frame, 8-bit, 12-bit stored as uint16 and 16-bit
   full-range frames; diameter 7, minmass 300 at 12 bit scaled by the gain. Ours
   (``tracking.locate``, default float64, and float32), ``trackpy.locate`` with the same
   parameters, and the code of commit 14002d7 (``--base``, run in a subprocess from that
   checkout): CPU and wall ms per frame, ratio, the fraction of trackpy's features matched
   within 0.01 px, our extra features, and whether every column is identical;
2. the whole ``rollers track`` (reading, detection on 2 processes, linking, writing) on a
   generated 16-bit movie (``--frames``, 100 rollers) and one a quarter as long, each written,
   measured and deleted in turn, with ``trackpy.batch(processes=2)`` + ``trackpy.link`` on
   the shorter one: frames/s and the extrapolation to a 56,400-frame movie;
3. peak memory (PSS summed over the process tree) at both lengths.

Run: ``.venv/bin/python benchmarks/bench_tracking.py --detect-only`` ([1], ~3 min) and
``nice .venv/bin/python benchmarks/bench_tracking.py --movie-only --frames 1000`` ([2]-[3],
8.4 GB of movie at a time). ``--accuracy SNR --size 320 --frames 240 --rollers 24 --seed
10`` prints instead the issue's accuracy list on a movie of simulated rollers.
"""

from __future__ import annotations

import os
import sys


def _threads_from_argv(default: int = 1) -> int:
    for k, arg in enumerate(sys.argv):
        if arg == "--threads" and k + 1 < len(sys.argv):
            return int(sys.argv[k + 1])
        if arg.startswith("--threads="):
            return int(arg.split("=", 1)[1])
    return default


# Every engine is held to --threads (default 1) before numpy, numba or OpenCV load: the
# BLAS/OpenMP pools read these at import, numba reads NUMBA_NUM_THREADS at import.
THREADS = _threads_from_argv()
for _name in (
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "NUMBA_NUM_THREADS",
):
    os.environ[_name] = str(THREADS)

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

MOVIE_FRAMES_5MIN = 56_400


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
    tree, sampled every 50 ms, the wall time and the CPU seconds of the tree (the last
    value seen of each process). Pss_Anon is the heap (the arrays); Pss_File the mapped
    libraries and files."""
    import psutil

    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    watched = psutil.Process(process.pid)
    peak = dict.fromkeys(("Rss", "Pss", "Pss_Anon", "Pss_File"), 0.0)
    cpu: dict[int, float] = {}
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            total = dict.fromkeys(peak, 0.0)
            try:
                for member in [watched, *watched.children(recursive=True)]:
                    for name, value in _rollup(member.pid).items():
                        total[name] += value
                    times = member.cpu_times()
                    cpu[member.pid] = times.user + times.system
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
    return {**peak, "seconds": time.perf_counter() - start, "cpu_seconds": sum(cpu.values())}


#: ADU per photon of the three cameras of the detection benchmark: 8-bit, 12-bit stored
#: as uint16, 16-bit using the full range. minmass scales with it (300 at 12 bit).
GAIN = {8: 0.2, 12: 1.0, 16: 48.0}
CASES = [(bits, n) for bits in (8, 12, 16) for n in (200, 1500)]


def blob_frame(
    rng: np.random.Generator, size: int, n_blobs: int, bit_depth: int, sigma: float = 1.0
) -> np.ndarray:
    """A frame drawn here, not by the project's renderer: Gaussian blobs (sigma ~1 px,
    300-900 photons peak) on a background gradient (100-330 photons), Poisson photon
    noise, Gaussian read noise, the camera's gain and clipping."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    photons = 100 + 150 * xx / size + 80 * yy / size
    reach = int(5 * sigma) + 1
    for (y, x), amplitude in zip(
        rng.uniform(8, size - 8, (n_blobs, 2)), rng.uniform(300, 900, n_blobs), strict=True
    ):
        rows = slice(int(y) - reach, int(y) + reach + 1)
        cols = slice(int(x) - reach, int(x) + reach + 1)
        r2 = (yy[rows, cols] - y) ** 2 + (xx[rows, cols] - x) ** 2
        photons[rows, cols] += amplitude * np.exp(-r2 / (2 * sigma**2))
    gain = GAIN[bit_depth]
    adu = rng.poisson(photons) * gain + rng.normal(0, 3 * max(gain, 0.5), photons.shape)
    adu = np.clip(np.rint(adu), 0, 2**bit_depth - 1)
    return adu.astype(np.uint8 if bit_depth == 8 else np.uint16)


def case_frames(bits: int, n_blobs: int, n_frames: int, size: int, seed: int) -> list:
    rng = np.random.default_rng([seed, bits, n_blobs])
    return [blob_frame(rng, size, n_blobs, bits) for _ in range(n_frames)]


def _timed(function, frames: list, rounds: int = 3) -> tuple[float, float, list]:
    """(wall ms, CPU ms) per frame of ``function`` over ``frames``, after one warm-up call:
    the best of ``rounds`` passes (on a shared machine the other jobs only ever add)."""
    function(frames[0])
    best_wall = best_cpu = np.inf
    for _ in range(rounds):
        wall, cpu = time.perf_counter(), time.process_time()
        results = [function(f) for f in frames]
        best_wall = min(best_wall, time.perf_counter() - wall)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    n = len(frames)
    return best_wall * 1e3 / n, best_cpu * 1e3 / n, results


def _agreement(theirs: list, ours: list, tolerance: float = 0.01) -> dict:
    """Fraction of trackpy's features with one of ours within ``tolerance`` px, our
    features with none of trackpy's within it, and whether every column is identical."""
    from scipy.spatial import cKDTree

    matched = total = extras = 0
    identical = True
    for a, b in zip(theirs, ours, strict=True):
        a_yx, b_yx = np.asarray(a[["y", "x"]], float), np.asarray(b[["y", "x"]], float)
        total += len(a_yx)
        if len(a_yx) and len(b_yx):
            d_ab, _ = cKDTree(b_yx).query(a_yx)
            d_ba, _ = cKDTree(a_yx).query(b_yx)
            matched += int(np.sum(d_ab < tolerance))
            extras += int(np.sum(d_ba >= tolerance))
        else:
            extras += len(b_yx)
        columns = ["y", "x", "mass", "size", "ecc", "signal", "raw_mass"]
        same_shape = len(a) == len(b)
        identical &= same_shape and all(
            np.array_equal(np.asarray(a[c], float), np.asarray(b[c], float)) for c in columns
        )
    return {"matched": matched / max(total, 1), "extras": extras, "identical": identical}


def _thread_report() -> str:
    import cv2
    import numba

    return (
        f"OpenCV {cv2.getNumThreads()}, numba {numba.get_num_threads()}, "
        f"OMP/MKL/OpenBLAS {os.environ['OMP_NUM_THREADS']}, scipy.fft workers {THREADS}"
    )


def _base_worker(base: str, n_frames: int, size: int, seed: int, out: str) -> None:
    """Subprocess mode: time the detection of the code at ``base`` (commit 14002d7,
    imported as top-level ``tracking``) on the same frames; features saved to ``out``."""
    sys.path.insert(0, base)
    import cv2

    from tracking.detect import locate as base_locate  # the pre-rename layout

    cv2.setNumThreads(THREADS)
    report = {}
    features = {}
    for bits, n_blobs in CASES:
        frames = case_frames(bits, n_blobs, n_frames, size, seed)
        minmass = 300 * GAIN[bits]
        wall, cpu, found = _timed(lambda f, m=minmass: base_locate(f, 7, minmass=m), frames)
        report[f"{bits}-{n_blobs}"] = {"wall": wall, "cpu": cpu}
        for k, table in enumerate(found):
            features[f"{bits}-{n_blobs}-{k}"] = table[["y", "x", "mass"]].to_numpy()
    np.savez(out, **features)
    print(json.dumps(report))


def _run_base(base: str, n_frames: int, size: int, seed: int, workdir: Path) -> dict | None:
    if not Path(base, "tracking", "detect.py").exists():
        return None
    out = workdir / "base_features.npz"
    env = {
        **os.environ,
        "PYTHONDONTWRITEBYTECODE": "1",
        "NUMBA_CACHE_DIR": str(workdir / "numba_base"),
        "PYTHONPATH": base,
    }
    command = [sys.executable, __file__, "--base-worker", base, "--threads", str(THREADS)]
    command += ["--detect-frames", str(n_frames), "--size", str(size), "--seed", str(seed)]
    command += ["--base-out", str(out)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        print(f"    base run failed: {done.stderr[-1500:]}", flush=True)
        return None
    timing = json.loads(done.stdout.strip().splitlines()[-1])
    stored = np.load(out)
    import pandas as pd

    for key in timing:
        timing[key]["features"] = [
            pd.DataFrame(stored[f"{key}-{k}"], columns=["y", "x", "mass"]) for k in range(n_frames)
        ]
    return timing


def detection_table(
    n_frames: int, size: int, seed: int, base: str, workdir: Path, cases: list | None = None
) -> list:
    """[1]: per case (default :data:`CASES`), ours (float64 and float32), trackpy.locate
    and the code of 14002d7, ms per frame (CPU and wall), ratios and agreement; every
    engine on THREADS threads."""
    import cv2
    import scipy.fft
    import trackpy
    from rollers.tracking import locate

    trackpy.quiet()
    cv2.setNumThreads(THREADS)
    before = _run_base(base, n_frames, size, seed, workdir) if base else None
    print(
        f"\n[1] detection per core: {n_frames} frames of {size}^2 px per case (best of 3 "
        "passes), diameter 7, "
        f"minmass 300 x gain (8-bit 60, 12-bit 300, 16-bit 14400); threads: {_thread_report()}"
    )
    print(
        "    case            trackpy ms    ours ms  ratio  agree   extra identical | float32 "
        "ms ratio agree | 14002d7 ms ratio agree   (ms: CPU per frame; wall in brackets)"
    )
    rows = []
    with scipy.fft.set_workers(THREADS):
        for bits, n_blobs in cases or CASES:
            frames = case_frames(bits, n_blobs, n_frames, size, seed)
            minmass = 300 * GAIN[bits]
            t_wall, t_cpu, theirs = _timed(
                lambda f, m=minmass: trackpy.locate(f, 7, minmass=m), frames
            )
            o_wall, o_cpu, ours = _timed(lambda f, m=minmass: locate(f, 7, minmass=m), frames)
            s_wall, s_cpu, single = _timed(
                lambda f, m=minmass: locate(f, 7, minmass=m, precision="float32"), frames
            )
            agree = _agreement(theirs, ours)
            agree32 = _agreement(theirs, single)
            row = {
                "case": f"{bits}-bit {n_blobs}",
                "features": float(np.mean([len(t) for t in theirs])),
                "trackpy": (t_cpu, t_wall),
                "ours": (o_cpu, o_wall),
                "float32": (s_cpu, s_wall),
                "agree": agree,
                "agree32": agree32,
            }
            text = (
                f"    {bits:2d}-bit {n_blobs:4d} ({row['features']:4.0f}) "
                f"{t_cpu:5.0f} [{t_wall:5.0f}] {o_cpu:4.1f} [{o_wall:5.1f}] "
                f"{t_cpu / o_cpu:5.1f}x {100 * agree['matched']:6.2f}% {agree['extras']:5d} "
                f"{'yes' if agree['identical'] else 'NO ':3s}      | {s_cpu:5.1f} "
                f"{t_cpu / s_cpu:5.1f}x {100 * agree32['matched']:6.2f}%"
            )
            if before is not None:
                old = before[f"{bits}-{n_blobs}"]
                old_agree = _agreement(theirs, old["features"])
                row["base"] = (old["cpu"], old["wall"])
                row["agree_base"] = old_agree
                text += (
                    f" | {old['cpu']:6.1f} {t_cpu / old['cpu']:5.1f}x "
                    f"{100 * old_agree['matched']:6.2f}%"
                )
            print(text, flush=True)
            rows.append(row)
    ratios = [r["trackpy"][0] / r["ours"][0] for r in rows]
    print(
        f"    ratio trackpy / ours (CPU): min {min(ratios):.1f}x, max {max(ratios):.1f}x "
        "(goal >= 10x, moonshot 20x); 'agree' = trackpy's features with one of ours within "
        "0.01 px, 'extra' = ours with none of trackpy's"
    )
    return rows


def write_movie(
    path: Path, n_frames: int, size: int, n_rollers: int, seed: int, bit_depth: int = 16
) -> None:
    """A movie drawn here (not by the project's renderer), streamed to a BigTIFF: rollers
    as Gaussian blobs (sigma 1.3 px, 600 photons peak) on the gradient of
    :func:`blob_frame`, moving at ~1.1 px per frame (240 um/s at 188 fps and 1.15 um/px)
    with a slowly turning heading, reflected at the edges. Photon noise in its Gaussian
    limit (>= 100 photons a pixel) plus read noise, so a 2048^2 frame costs ~0.1 s."""
    import tifffile

    rng = np.random.default_rng(seed)
    position = rng.uniform(10, size - 10, (n_rollers, 2))
    heading = rng.uniform(0, 2 * np.pi, n_rollers)
    step = 240.0 / 188.0 / 1.15
    gain = GAIN[bit_depth]
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    photons = 100 + 150 * xx / size + 80 * yy / size
    mean_adu = (gain * photons).astype(np.float32)
    sigma_adu = np.sqrt(gain**2 * photons + (3 * gain) ** 2).astype(np.float32)
    top = 2**bit_depth - 1
    with tifffile.TiffWriter(path, bigtiff=True) as tiff:
        for _ in range(n_frames):
            frame = rng.standard_normal((size, size), dtype=np.float32)
            frame *= sigma_adu
            frame += mean_adu
            for y, x in position:
                rows = slice(max(int(y) - 6, 0), int(y) + 7)
                cols = slice(max(int(x) - 6, 0), int(x) + 7)
                r2 = (yy[rows, cols] - y) ** 2 + (xx[rows, cols] - x) ** 2
                blob = 600 * np.exp(-r2 / (2 * 1.3**2))
                shot = np.sqrt(gain**2 * blob) * rng.standard_normal(blob.shape)
                frame[rows, cols] += gain * blob + shot
            np.clip(frame, 0, top, out=frame)
            np.rint(frame, out=frame)
            tiff.write(frame.astype(np.uint16), contiguous=True)
            heading += rng.normal(0, 0.1, n_rollers)
            position += step * np.column_stack([np.sin(heading), np.cos(heading)])
            low, high = 8.0, size - 9.0
            for axis in (0, 1):
                below, above = position[:, axis] < low, position[:, axis] > high
                position[below, axis] = 2 * low - position[below, axis]
                position[above, axis] = 2 * high - position[above, axis]
                flip = below | above
                if axis == 0:
                    heading[flip] = np.pi - heading[flip]
                else:
                    heading[flip] = -heading[flip]


def _track_command(movie: Path, minmass: float, processes: int) -> list[str]:
    rollers = str(Path(sys.executable).with_name("rollers"))
    return [
        rollers,
        "track",
        str(movie),
        "--pixel-size",
        "1.15",
        "--fps",
        "188",
        "--diameter",
        "7",
        "--processes",
        str(processes),
        "--minmass",
        str(minmass),
        "--no-progress",
        "-o",
        str(movie.with_suffix(".parquet")),
    ]


def _trackpy_batch_command(movie: Path, minmass: float) -> list[str]:
    """trackpy.batch(processes=2) + trackpy.link + filter_stubs in a fresh process (its
    memory measured the same way), frames read by tifffile's memory map."""
    code = f"""
import warnings, tifffile, trackpy
from rollers.tracking.link import default_search_range, expected_step_px
trackpy.quiet()
warnings.simplefilter("ignore")
if __name__ == "__main__":
    frames = tifffile.memmap({str(movie)!r})
    features = trackpy.batch(frames, 7, minmass={minmass}, processes=2)
    search = default_search_range(expected_step_px(240.0, 188.0, 1.15), 3, None)
    linked = trackpy.link(features, search, memory=3)
    trackpy.filter_stubs(linked, 10).to_parquet({str(movie.with_suffix(".tp.parquet"))!r})
"""
    return [sys.executable, "-c", code]


def whole_movie(args, workdir: Path) -> None:
    """[2] + [3]: `rollers track` end to end on a generated movie at two lengths (time,
    peak memory), trackpy.batch(processes=2) + link on the shorter one, side by side."""
    import pandas as pd

    minmass = 300 * GAIN[16] * 1.3**2  # blobs of sigma 1.3 carry 1.7x the mass of sigma 1
    lengths = (args.frames, args.frames // 4)
    print(
        f"\n[2] whole `rollers track` (reading, detection on {args.processes} processes, "
        f"linking, writing) on movies of {args.size}^2 px, 16-bit, {args.rollers} rollers; "
        f"{lengths[0]} and {lengths[1]} frames (each written, measured, deleted)",
        flush=True,
    )
    measured = {}
    for n_frames in lengths:
        movie = workdir / f"movie_{n_frames}.tif"
        start = time.perf_counter()
        write_movie(movie, n_frames, args.size, args.rollers, seed=args.seed)
        size_gb = movie.stat().st_size / 1e9
        print(f"    wrote {movie.name}: {size_gb:.2f} GB in {time.perf_counter() - start:.0f} s")
        peak = _peak_memory(_track_command(movie, minmass, args.processes))
        tracks = pd.read_parquet(movie.with_suffix(".parquet"), columns=["particle"])
        rate = n_frames / peak["seconds"]
        measured[n_frames] = peak
        print(
            f"    rollers track {n_frames:5d} frames: {peak['seconds']:7.1f} s = {rate:5.2f} "
            f"frames/s -> {MOVIE_FRAMES_5MIN / rate / 60:5.1f} min for {MOVIE_FRAMES_5MIN} "
            f"frames; CPU {peak['cpu_seconds']:.0f} s ({1e3 * peak['cpu_seconds'] / n_frames:.0f}"
            f" ms/frame); peak PSS {peak['Pss']:5.0f} MB (RSS {peak['Rss']:5.0f}); "
            f"{tracks['particle'].nunique()} tracks, {len(tracks)} positions",
            flush=True,
        )
        if n_frames == lengths[1] and not args.skip_trackpy:
            theirs = _peak_memory(_trackpy_batch_command(movie, minmass))
            linked = pd.read_parquet(movie.with_suffix(".tp.parquet"), columns=["particle"])
            trate = n_frames / theirs["seconds"]
            print(
                f"    trackpy.batch(2)+link {n_frames:5d} frames: {theirs['seconds']:7.1f} s = "
                f"{trate:5.2f} frames/s -> {MOVIE_FRAMES_5MIN / trate / 60:5.1f} min; CPU "
                f"{1e3 * theirs['cpu_seconds'] / n_frames:.0f} ms/frame; peak "
                f"PSS {theirs['Pss']:5.0f} MB; {linked['particle'].nunique()} tracks; "
                f"ratio {rate / trate:.1f}x (wall), "
                f"{theirs['cpu_seconds'] / peak['cpu_seconds']:.1f}x (CPU)",
                flush=True,
            )
        movie.unlink()
    long, short = (measured[n] for n in lengths)
    steady = (lengths[0] - lengths[1]) / max(long["seconds"] - short["seconds"], 1e-9)
    cpu_per_frame = (long["cpu_seconds"] - short["cpu_seconds"]) / (lengths[0] - lengths[1])
    print(
        f"    steady rate (long minus short): {steady:5.2f} frames/s -> "
        f"{MOVIE_FRAMES_5MIN / steady / 60:5.1f} min for {MOVIE_FRAMES_5MIN} frames "
        f"(+ {short['seconds'] - lengths[1] / steady:.0f} s fixed); CPU "
        f"{1e3 * cpu_per_frame:.0f} ms/frame -> on 2 free cores "
        f"{MOVIE_FRAMES_5MIN * cpu_per_frame / 2 / 60:5.1f} min; load average now "
        f"{os.getloadavg()[0]:.1f}"
    )
    print(
        f"[3] peak memory: {lengths[1]} frames PSS {short['Pss']:.0f} MB, {lengths[0]} frames "
        f"PSS {long['Pss']:.0f} MB: growth {long['Pss'] - short['Pss']:+.0f} MB for "
        f"{lengths[0] / lengths[1]:.0f}x the length"
    )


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


def write_short_movie(path: Path, n_frames: int = 300, seed: int = 5) -> None:
    """A bulk_water-like movie (trackpy's walkthrough): 300 frames of 424 x 640 px, 8-bit,
    ~100 dark beads of ~9 px on a bright background, Brownian steps of ~1 px."""
    import tifffile

    rng = np.random.default_rng(seed)
    height, width = 424, 640
    position = rng.uniform(10, (height - 10, width - 10), (100, 2))
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    with tifffile.TiffWriter(path) as tiff:
        for _ in range(n_frames):
            image = np.full((height, width), 200.0)
            for y, x in position:
                rows = slice(max(int(y) - 10, 0), int(y) + 11)
                cols = slice(max(int(x) - 10, 0), int(x) + 11)
                r2 = (yy[rows, cols] - y) ** 2 + (xx[rows, cols] - x) ** 2
                image[rows, cols] -= 120 * np.exp(-r2 / (2 * 2.5**2))
            noisy = np.clip(image + rng.normal(0, 6, image.shape), 0, 255)
            tiff.write(noisy.astype(np.uint8), photometric="minisblack", contiguous=True)
            position += rng.normal(0, 1.0, position.shape)
            position = np.clip(position, 10, (height - 11, width - 11))


def short_movie(workdir: Path) -> None:
    """[4] issue 15 item 7: a short movie end to end, fresh processes on both sides."""
    movie = workdir / "short.tif"
    write_short_movie(movie)
    rollers = str(Path(sys.executable).with_name("rollers"))
    ours = [rollers, "track", str(movie), "--pixel-size", "0.35", "--fps", "24"]
    ours += ["--diameter", "11", "--minmass", "20", "--invert", "--search-range", "5"]
    ours += ["--min-length", "1", "--no-progress", "-o", str(movie.with_suffix(".parquet"))]
    code = f"""
import warnings, tifffile, trackpy
trackpy.quiet(); warnings.simplefilter("ignore")
if __name__ == "__main__":
    frames = tifffile.imread({str(movie)!r})
    features = trackpy.batch(frames, 11, minmass=20, invert=True)
    trackpy.link(features, 5, memory=3).to_parquet({str(movie.with_suffix(".tp.parquet"))!r})
"""
    theirs = [sys.executable, "-c", code]
    print(
        "\n[4] short movie (300 frames of 424 x 640 px, 8-bit, dark beads; diameter 11, "
        "minmass 20, invert, search range 5), each a fresh process, 3 rounds alternating"
    )
    import resource

    def children_cpu() -> float:
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime

    names = ("rollers track", "trackpy batch + link")
    times: dict[str, list[float]] = {name: [] for name in names}
    cpu: dict[str, list[float]] = {name: [] for name in names}
    for _ in range(3):
        for name, command in zip(names, (ours, theirs), strict=True):
            start, start_cpu = time.perf_counter(), children_cpu()
            subprocess.run(command, check=True, capture_output=True)
            times[name].append(time.perf_counter() - start)
            cpu[name].append(children_cpu() - start_cpu)
    for name in names:
        print(
            f"    {name:22s}: wall "
            + ", ".join(f"{v:5.1f}" for v in times[name])
            + " s; CPU "
            + ", ".join(f"{v:5.1f}" for v in cpu[name])
            + " s (whole process, start-up included)"
        )
    wall = np.median(times[names[1]]) / np.median(times[names[0]])
    used = np.median(cpu[names[1]]) / np.median(cpu[names[0]])
    print(f"    median ratio trackpy / ours: {wall:.1f}x wall, {used:.1f}x CPU")
    movie.unlink()


def _warm_worker() -> None:
    """Compile (or load from numba's cache) the fast engine's kernels on a worker."""
    from rollers.tracking import locate

    frame = np.zeros((32, 32), np.uint16)
    frame[14:19, 14:19] = 100
    locate(frame, 5, engine="fast")


def cluster_scaling(args, workdir: Path) -> None:
    """[5] `track_movie(scheduler=...)` on 1 and 2 Dask workers (a separately started
    ``dask scheduler`` and ``dask worker --nworkers N --nthreads 1`` on 127.0.0.1) against
    the local run with 1 process; every run's tracks compared with the local ones."""
    from distributed import Client
    from rollers.tracking import track_movie

    movie = workdir / "cluster.tif"
    write_movie(movie, args.frames, args.size, args.rollers, seed=args.seed)
    minmass = 300 * GAIN[16] * 1.3**2
    options = {"diameter": 7, "minmass": minmass, "progress": False}
    dask = str(Path(sys.executable).with_name("dask"))
    scheduler_file = workdir / "scheduler.json"
    scheduler_file.unlink(missing_ok=True)
    common = ["--no-dashboard", "--scheduler-file", str(scheduler_file)]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    print(
        f"\n[5] Dask: {args.frames} frames of {args.size}^2 px, {args.rollers} rollers, "
        "chunks of 32 frames; wall seconds of track_movie (detection on the cluster, "
        "linking and writing here)",
        flush=True,
    )
    start = time.perf_counter()
    local = track_movie(movie, 1.15, 188.0, processes=1, **options)
    t_local = time.perf_counter() - start
    print(f"    local, 1 process      : {t_local:6.1f} s ({len(local)} positions)")
    scheduler = subprocess.Popen(
        [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", *common], **quiet
    )
    try:
        while not scheduler_file.exists():
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        for n_workers in (1, 2):
            worker = [dask, "worker", "--host", "127.0.0.1", "--nworkers", str(n_workers)]
            workers = subprocess.Popen([*worker, "--nthreads", "1", *common], **quiet)
            try:
                with Client(address, set_as_default=False) as client:
                    client.wait_for_workers(n_workers, timeout=120)
                    # Imports and compiled kernels loaded first: a long-running cluster's
                    # state, not its start-up, is what a movie meets.
                    client.run(_warm_worker)
                start = time.perf_counter()
                remote = track_movie(
                    movie,
                    1.15,
                    188.0,
                    scheduler=address,
                    chunk_cache=workdir / f"chunks_{n_workers}",
                    **options,
                )
                seconds = time.perf_counter() - start
                same = remote.reset_index(drop=True).equals(local.reset_index(drop=True))
                print(
                    f"    Dask, {n_workers} worker(s)    : {seconds:6.1f} s "
                    f"({args.frames / seconds:5.2f} frames/s), tracks identical to local: "
                    f"{same}",
                    flush=True,
                )
            finally:
                workers.terminate()
                workers.wait(timeout=60)
            if n_workers == 2:
                # Every chunk cached: what is left is this process's serial part (reading
                # the chunks, linking, writing), the floor of any cluster's time.
                start = time.perf_counter()
                track_movie(
                    movie,
                    1.15,
                    188.0,
                    scheduler=address,
                    chunk_cache=workdir / "chunks_2",
                    **options,
                )
                serial = time.perf_counter() - start
                print(f"    all chunks cached    : {serial:6.1f} s (linking + I/O here)")
    finally:
        scheduler.terminate()
        scheduler.wait(timeout=60)
    movie.unlink()
    print(f"    load average now {os.getloadavg()[0]:.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="threads of every engine (1)")
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--detect-frames", type=int, default=5, help="frames per case (5)")
    parser.add_argument(
        "--base", default="/work/base", help="checkout of the 'before' code (14002d7)"
    )
    parser.add_argument("--detect-only", action="store_true", help="only [1]")
    parser.add_argument("--movie-only", action="store_true", help="only [2] and [3]")
    parser.add_argument("--short-only", action="store_true", help="only [4]: a short movie")
    parser.add_argument("--cluster-only", action="store_true", help="only [5]: 1 vs 2 Dask workers")
    parser.add_argument(
        "--cases",
        default=None,
        help="[1] only these cases, in this order, e.g. 16-1500,12-1500,16-1500 "
        "(BITS-FEATURES; default all six)",
    )
    parser.add_argument("--frames", type=int, default=1000, help="long movie (1000 frames)")
    parser.add_argument("--rollers", type=int, default=100)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--skip-trackpy", action="store_true", help="[2] without trackpy")
    parser.add_argument("--workdir", default=None)
    parser.add_argument(
        "--accuracy",
        type=float,
        default=None,
        metavar="SNR",
        help="no timing: the issue's accuracy list on simulated rollers at this SNR "
        "(use with --size, --frames, --rollers, --seed)",
    )
    parser.add_argument("--seed", type=int, default=10)
    parser.add_argument("--base-worker", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--base-out", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.base_worker:
        _base_worker(args.base_worker, args.detect_frames, args.size, args.seed, args.base_out)
        return
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix="bench_tracking_"))
    workdir.mkdir(parents=True, exist_ok=True)
    if args.accuracy is not None:
        movie = workdir / "accuracy.tif"
        _accuracy(movie, args.size, args.frames, args.rollers, args.accuracy, args.seed)
        movie.unlink()
        return
    print(f"load average before: {os.getloadavg()}, threads per engine: {THREADS}", flush=True)
    if args.short_only:
        short_movie(workdir)
        return
    if args.cluster_only:
        cluster_scaling(args, workdir)
        return
    if not args.movie_only:
        cases = None
        if args.cases:
            cases = [tuple(int(v) for v in c.split("-")) for c in args.cases.split(",")]
        detection_table(args.detect_frames, args.size, args.seed, args.base, workdir, cases)
    if not args.detect_only:
        whole_movie(args, workdir)
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
