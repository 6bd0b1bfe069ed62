"""A trackpy-walkthrough-like case, end to end: trackpy's habits against rollers'.

Renders a Brownian-bead movie with the independent renderer of ``tests/_beads.py`` (the
walkthrough's ``bulk_water`` kind: ~300 frames, 1 um beads as dark Airy spots on a bright
background, 24 fps, 0.35 um/px, D = 0.4 um^2/s, a drift of about 6.6 um over the movie),
then:

1. trackpy as its walkthrough does (batch with diameter 11 and invert, link 5 px with
   memory 3, filter_stubs 25, compute/subtract drift, emsd, power law) and writes the
   trackpy table to CSV;
2. prints the shell commands a trackpy user runs on that CSV with rollers, and runs them;
3. ``rollers track`` on the movie at its defaults, then trackpy's own functions (emsd,
   imsd, compute_drift, filter_stubs) on our table against ``rollers analyze`` on it.

Run: ``.venv/bin/python scripts/walkthrough_beads.py --out out/walkthrough``
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

PIXEL_UM, FPS, D_UM2_S = 0.35, 24.0, 0.4


def render_movie(path: Path, n_frames: int, seed: int) -> None:
    import tifffile
    from _beads import brownian_tracks, render

    shape = (424, 512)
    drift_px = (6.0 / PIXEL_UM / n_frames, 2.7 / PIXEL_UM / n_frames)  # 6.6 um in all
    truth = brownian_tracks(
        150, n_frames, shape, diffusion_px2=D_UM2_S / (PIXEL_UM**2 * FPS), drift_px=drift_px,
        seed=seed,
    )  # fmt: skip
    frames = render(
        truth, shape, spot="airy", size_px=4.0, contrast=-45.0, photons=6.0, seed=seed + 1
    )
    tifffile.imwrite(path, frames)
    truth.to_csv(path.with_suffix(".truth.csv"), index=False)


def trackpy_walkthrough(movie: Path, out: Path) -> dict:
    import tifffile
    import trackpy as tp

    tp.quiet()
    frames = tifffile.imread(movie)
    start = time.perf_counter()
    features = tp.batch(frames, 11, invert=True, minmass=200, processes=1)
    linked = tp.link(features, 5, memory=3)
    long = tp.filter_stubs(linked, 25)
    drift = tp.compute_drift(long)
    moved = tp.subtract_drift(long.copy(), drift)
    elapsed = time.perf_counter() - start
    long.to_csv(out / "tp.csv")
    numbers = {"time_s": elapsed, "n_particles": int(long["particle"].nunique())}
    for name, table in (("as tracked", long), ("drift subtracted", moved)):
        emsd = tp.emsd(table, PIXEL_UM, FPS)
        fit = tp.utils.fit_powerlaw(emsd, plot=False)
        numbers[name] = {"n": float(fit["n"].iloc[0]), "A": float(fit["A"].iloc[0])}
    numbers["drift_total_um"] = float(np.hypot(*drift.iloc[-1].to_numpy()) * PIXEL_UM)
    return numbers


def rollers(*args: str) -> str:
    command = [sys.executable, "-m", "rollers", *args]
    print("$ rollers " + " ".join(shlex.quote(a) for a in args), flush=True)
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    print(result.stdout + result.stderr, end="")
    if result.returncode:
        raise SystemExit(result.returncode)
    return result.stdout


def power_law(t: np.ndarray, msd: np.ndarray) -> tuple[float, float]:
    slope, intercept = np.polyfit(np.log(t), np.log(msd), 1)
    return float(slope), float(np.exp(intercept))


def ours_against_trackpy(table_path: Path) -> dict:
    import trackpy as tp

    from rollers import analysis

    table = analysis.read_table(table_path)
    mpp, fps = table.attrs["pixel_size"], table.attrs["fps"]
    theirs = tp.emsd(table, mpp=mpp, fps=fps)
    ours = analysis.emsd(table)
    pooled = analysis.msd(table, max_lag_frames=100).iloc[1:]
    imsd = tp.imsd(table, mpp=mpp, fps=fps, max_lagtime=10)
    per = analysis.msd_per_particle(table, 10)
    rows = [list(per.particle).index(p) for p in imsd.columns]
    drift_tp = tp.compute_drift(table)
    drift_ours = analysis.compute_drift(table)
    stubs = tp.filter_stubs(table, 25)
    return {
        "emsd max relative difference (analysis.emsd vs tp.emsd)": float(
            np.max(np.abs(ours["msd"].to_numpy() / theirs.to_numpy() - 1))
        ),
        "pair-weighted msd vs tp.emsd, max relative difference": float(
            np.max(np.abs(pooled["msd"].to_numpy() / theirs.to_numpy() - 1))
        ),
        "imsd max relative difference": float(
            np.nanmax(np.abs(per.value[rows, 1:11].T / imsd.to_numpy() - 1))
        ),
        "drift max difference um": float(
            np.max(
                np.abs(drift_ours[["x", "y"]].to_numpy() - drift_tp[["x", "y"]].to_numpy() * mpp)
            )
        ),
        "filter_stubs(25) particles": int(stubs["particle"].nunique()),
        "power law tp.emsd (n, A)": power_law(theirs.index.to_numpy(), theirs.to_numpy()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "walkthrough")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    movie = out / "beads.tif"
    if not movie.exists():
        render_movie(movie, args.frames, args.seed)
    report: dict = {"trackpy walkthrough": trackpy_walkthrough(movie, out)}
    csv = out / "tp.csv"
    for name, extra in (("tp_raw", []), ("tp_drift", ["--subtract-drift"])):
        rollers("analyze", str(csv), "--pixel-size", "0.35", "--fps", "24",
                "--out", str(out / name), "--no-figures", *extra)  # fmt: skip
        summary = json.loads((out / name / "summary.json").read_text())
        report[f"rollers analyze tp.csv {' '.join(extra)}".strip()] = {
            "alpha": summary["alpha"],
            "alpha_sd": summary["alpha_sd"],
            "drift_um_s": summary["drift"]["speed"],
            "drift_total_um": summary["drift"]["total_displacement"],
        }
    start = time.perf_counter()
    rollers("track", str(movie), "--pixel-size", "0.35", "--fps", "24", "--invert",
            "-o", str(out / "ours.parquet"), "-q")  # fmt: skip
    report["rollers track time_s"] = time.perf_counter() - start
    report["trackpy functions on our table"] = ours_against_trackpy(out / "ours.parquet")
    for name, extra in (("ours_raw", []), ("ours_drift", ["--subtract-drift"])):
        rollers("analyze", str(out / "ours.parquet"), "--out", str(out / name),
                "--no-figures", *extra)  # fmt: skip
        summary = json.loads((out / name / "summary.json").read_text())
        report[f"rollers analyze ours.parquet {' '.join(extra)}".strip()] = {
            "alpha": summary["alpha"],
            "alpha_sd": summary["alpha_sd"],
            "windows": summary["alpha_windows"]["start"],
        }
    print(json.dumps(report, indent=2))
    (out / "walkthrough.json").write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
