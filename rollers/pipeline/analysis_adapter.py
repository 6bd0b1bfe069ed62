"""The analysis stage: one tracked movie and its posts through :func:`analysis.analyze_table`.

Writes into the stage folder: ``summary.json`` (analysis.summarize's numbers, plus the
segmentation's densities), ``numbers.json`` (the report's rows: value, error, unit),
the curves as Parquet (``speed_pdf``, ``msd``, ``vacf``, ``alpha_t``, ``radial``) and the
single-movie figures as PNG (``figures/*.png``, from :mod:`analysis.plots`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from rollers.analysis.summary import unit_ratio
from rollers.core import InputError
from rollers.core.jsonio import write_json
from rollers.report import Number

CURVES = ("speed_pdf", "msd", "vacf", "alpha_t", "radial")
#: Keys of ``[analysis]`` in the experiment TOML (keywords of analysis.analyze_table).
ANALYSIS_KEYS = (
    "n_bootstrap",
    "seed",
    "lag_frames",
    "correct_localization_error",
    "subtract_drift",
)


def analyze_to_folder(
    acquisition: Any,
    track_folder: Path,
    segment_folder: Path,
    folder: Path,
    *,
    settings: Mapping[str, Any],
    progress: bool = True,
) -> dict[str, Any]:
    """Run the analysis of one movie and write its outputs into ``folder``."""
    from rollers.analysis import analyze_table, read_table
    from rollers.analysis.plots import analysis_figures, png_bytes
    from rollers.lattice.core import load_lattice

    table = read_table(Path(track_folder) / "tracks.parquet")
    lattice = load_lattice(Path(segment_folder) / "lattice.parquet")
    segmentation = json.loads((Path(segment_folder) / "segmentation.json").read_text())
    unknown = sorted(set(settings) - set(ANALYSIS_KEYS))
    if unknown:
        raise InputError(f"unknown [analysis] key '{unknown[0]}'; allowed: {list(ANALYSIS_KEYS)}")
    # A movie without posts (rho = 0) has no radial density; analysis needs centres.
    obstacles = lattice if lattice.n > 0 else None
    result = analyze_table(
        table,
        obstacles,
        radius=acquisition.roller_radius_um,
        b=acquisition.post_radius_um,
        progress=progress,
        **dict(settings),
    )
    summary = {**result.summary, "segmentation": segmentation}
    if obstacles is None:
        summary["assumed"] = [*summary.get("assumed", []), "no posts found: no radial density"]
    _write_json(folder / "summary.json", summary)
    numbers = movie_numbers(acquisition.name, summary, result)
    _write_json(folder / "numbers.json", [n.__dict__ for n in numbers])
    for name, frame in _curve_frames(result).items():
        frame.to_parquet(folder / f"{name}.parquet", index=False)
    figures = folder / "figures"
    figures.mkdir()
    for name, figure in analysis_figures(result).items():
        (figures / f"{name}.png").write_bytes(png_bytes(figure, dpi=100))
    return {"v0": summary.get("v0"), "alpha": summary.get("alpha")}


def _curve_frames(result: Any) -> dict[str, pd.DataFrame]:
    centers, density = result.speed_pdf
    frames = {
        "speed_pdf": pd.DataFrame({"v": centers, "pdf": density}),
        "msd": result.msd,
        "vacf": result.vacf,
        "alpha_t": result.alpha_t,
    }
    if result.radial is not None:
        frames["radial"] = result.radial
    return {k: pd.DataFrame(v).reset_index(drop=True) for k, v in frames.items()}


def movie_numbers(name: str, summary: Mapping[str, Any], result: Any = None) -> list[Number]:
    """The report's rows for one movie: every number with its error and unit."""
    units = summary.get("units", {})
    length = units.get("length", "um")
    time = units.get("time", "s")
    seg = summary.get("segmentation", {})
    n_posts = seg.get("n_posts") or 0
    rho_b2 = _num(seg.get("rho_pi_b2_count"))
    counts = summary.get("counts", {})
    drift = summary.get("drift") or {}
    radial_l = _num(summary.get("radial_range_l"))
    bin_width = _radial_bin(result)
    rows = [
        (
            "rho_pi_b2",
            "obstacle density rho pi b^2",
            obstacle_density(seg),
            None,
            "",
            "-ln(1 - covered fraction): exact on average for posts placed at random, and "
            "blind to posts hidden under others (which the count below misses)",
        ),
        (
            "rho_pi_b2_count",
            "obstacle density rho pi b^2 (post count)",
            rho_b2,
            rho_b2 / math.sqrt(n_posts) if n_posts else None,
            "",
            "posts found centred in the field / field area x pi b^2; error: Poisson sqrt(n)/n",
        ),
        (
            "rho_pi_b2_count_corrected",
            "obstacle density rho pi b^2 (count + hidden posts)",
            _num(seg.get("rho_pi_b2_count_corrected")),
            None,
            "",
            "the post count corrected for the Poisson posts no picture shows "
            f"(hidden fraction {_num(seg.get('hidden_fraction')):.3f}; lattice.segmentation)"
            + (f"; {seg['density_check']}" if seg.get("density_check") else ""),
        ),
        ("n_posts", "posts in the field", float(n_posts), None, "", "segmentation"),
        (
            "b",
            "post radius b",
            _num(seg.get("b_um")),
            _num(seg.get("b_spread_um")),
            length,
            "given, or fitted by the segmentation; error: spread of per-post radii",
        ),
        (
            "v0",
            "typical speed v0",
            _num(summary.get("v0")),
            None,
            unit_ratio(length, time),
            "peak of the speed PDF (Fig. 2a)",
        ),
        (
            "D_half",
            "angular diffusivity D = 1/t_half",
            _num(summary.get("D_half")),
            _num(summary.get("D_half_sd")),
            unit_ratio("1", time),
            "inverse half-decorrelation time of the VACF (Fig. 2b); error: bootstrap 1 sd",
        ),
        (
            "D_fit",
            "angular diffusivity (exponential fit)",
            _num(summary.get("D_fit")),
            _num(summary.get("D_fit_sd")),
            unit_ratio("1", time),
            "fit of exp(-D t) to the early VACF",
        ),
        ("t_half", "VACF half-decorrelation time", _num(summary.get("t_half")), None, time, ""),
        (
            "localization_error",
            "tracking error per coordinate",
            _num(summary.get("localization_error")),
            None,
            length,
            "static localisation error from 4th differences of the tracks (analysis.noise)",
        ),
        (
            "alpha",
            "MSD exponent alpha",
            _num(summary.get("alpha")),
            _num(summary.get("alpha_sd")),
            "",
            "mean of power-law fits in 7 windows of v0 t/(2b) (Fig. 2d); error: 1 sd",
        ),
        (
            "l",
            "interaction range l (radial density plateau)",
            radial_l,
            bin_width,
            length,
            "where the density around isolated posts plateaus (Fig. 1a); error: bin size",
        ),
        (
            "l_c",
            "largest cluster extent l_c",
            _num(summary.get("l_c")),
            None,
            length,
            "maximal Feret diameter of the largest explored cluster (Fig. 1b-d)",
        ),
        ("L", "observation window width L", _num(summary.get("L")), None, length, ""),
        (
            "l_c_over_L",
            "normalised cluster extent l_c/L",
            _num(summary.get("l_c_over_L")),
            None,
            "",
            "Fig. 1e",
        ),
        (
            "drift_speed",
            "ensemble drift speed",
            _num(drift.get("speed")),
            None,
            f"{length}/{time}",
            f"mean displacement of all particles per frame (trackpy.compute_drift); "
            f"{_num(drift.get('fraction_of_msd')):.0%} of the MSD at "
            f"{_num(drift.get('at_lag')):.3g} {time}; "
            + ("subtracted" if drift.get("subtracted") else "not subtracted"),
        ),
        ("n_trajectories", "trajectories", _num(counts.get("particles")), None, "", ""),
        ("n_positions", "tracked positions", _num(counts.get("rows")), None, "", ""),
    ]
    return [
        Number(name, key, label, value, error, unit, note)
        for key, label, value, error, unit, note in rows
    ]


def obstacle_density(segmentation: Mapping[str, Any]) -> float:
    """The pipeline's rho pi b^2: from the covered area, else from the post count.

    Posts are placed at random and overlap (paper, Appendix A), so the free area fraction
    is exp(-rho pi b^2) on average and ``-ln(1 - covered)`` estimates rho pi b^2 without
    having to see every post; counting misses the posts hidden under others (5-10 % of
    them at rho pi b^2 ~ 0.7-1.1 on synthetic pictures).
    """
    covered = _num(segmentation.get("rho_pi_b2_covered"))
    return covered if math.isfinite(covered) else _num(segmentation.get("rho_pi_b2_count"))


def read_numbers(folder: Path) -> list[Number]:
    """The rows written by :func:`analyze_to_folder` (or by the compare stage)."""
    return [Number(**row) for row in json.loads((Path(folder) / "numbers.json").read_text())]


def read_curve(folder: Path, name: str) -> pd.DataFrame | None:
    """One curve of an analysis (or compare) stage folder, None if it was not measured."""
    path = Path(folder) / f"{name}.parquet"
    if not path.is_file():
        return None
    frame = pd.read_parquet(path)
    # Tracking writes um and s; the plots read the units from attrs.
    frame.attrs = {"length_unit": "um", "time_unit": "s"}
    return frame


def _radial_bin(result: Any) -> float | None:
    radial = getattr(result, "radial", None)
    if radial is None or "r_hi" not in radial:
        return None
    return float((radial["r_hi"] - radial["r_lo"]).median())


def _num(value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return math.nan
    return number


def _write_json(path: Path, payload: Any) -> None:
    write_json(path, payload)
