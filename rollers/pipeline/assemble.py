"""The report stage: every movie's outputs and the across-density figures in one page.

Across movies (one per obstacle density) it draws, with :mod:`analysis.plots`: speed PDFs
(Fig. 2a), D versus rho pi b^2 with its linear fit and the VACFs (Fig. 2b), the MSDs
(Fig. 2c), alpha versus rho pi b^2 (Fig. 2d) and l_c/L versus rho pi b^2 (Fig. 1e),
with the critical density of the hard-core model marked: rho_c pi b^2 = 0.73, from
rho_c pi (b + a)^2 = phi_L (paper, last section) with the measured a and b.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from rollers.lattice.percolation import MERTENS_MOORE_PHI_C, critical_density
from rollers.pipeline.analysis_adapter import obstacle_density, read_curve, read_numbers
from rollers.report import Number, ReportContent, ReportFigure, figure_png, write_report

SINGLE_MOVIE_FIGURES = (
    (
        "fig1bd_clusters",
        "Explored clusters (Fig. 1b-d)",
        "Region swept by the rollers (disc of radius a along every trajectory); the largest "
        "cluster in red, the others in yellow, the segmented posts in grey.",
    ),
    (
        "fig1a_radial_density",
        "Radial density around isolated posts (Fig. 1a)",
        "Roller density around posts with no other post nearby, normalised by the far density; "
        "the dashed line is the interaction range l where it plateaus.",
    ),
)


def assemble_report(
    experiment: Any,
    per_movie: Mapping[str, Mapping[str, Any]],
    out: Path,
    *,
    records: list[Any],
    command: str = "",
) -> tuple[Path, Path]:
    """Write ``report.html`` and ``summary.json`` from the finished stage folders."""
    content = ReportContent(
        title=f"rollers report: {experiment.name}",
        description=experiment.description,
        command=command,
        parameters=experiment.describe(),
    )
    summaries: dict[str, dict[str, Any]] = {}
    for name, stages in per_movie.items():
        analyze = stages["analyze"].path
        summaries[name] = json.loads((analyze / "summary.json").read_text())
        content.numbers.extend(read_numbers(analyze))
        if "compare" in stages:
            content.numbers.extend(read_numbers(stages["compare"].path))
            compare = json.loads((stages["compare"].path / "compare.json").read_text())
            content.warnings.extend(f"{name}: {w}" for w in compare.get("warnings", []))
            content.parameters.setdefault("model", {})[name] = compare
        for assumed in summaries[name].get("assumed", []):
            content.warnings.append(f"{name}: {assumed}")
        segmentation = summaries[name].get("segmentation", {})
        if not segmentation.get("densities_agree", True):  # the segmentation's self-check
            content.warnings.append(f"{name}: post density: {segmentation['density_check']}")
    acquisitions = {a.name: a for a in experiment.acquisitions}
    a = next(iter(acquisitions.values())).roller_radius_um
    b = next(iter(acquisitions.values())).post_radius_um
    rho_c = critical_density(a, b)
    content.numbers.append(
        Number(
            "all",
            "rho_c_pi_b2",
            "critical density rho_c pi b^2 (hard-core model)",
            rho_c,
            None,
            "",
            f"phi_L (b/(b+a))^2 with phi_L = {MERTENS_MOORE_PHI_C}, a = {a:g}, b = {b:g}",
        )
    )
    content.figures.extend(_across_figures(per_movie, summaries, rho_c, content.numbers))
    for name, stages in per_movie.items():
        content.figures.extend(_movie_figures(name, stages))
    content.stages = [
        {
            "stage": r.spec.stage,
            "label": r.spec.label,
            "cached": r.cached,
            "seconds": r.seconds,
            "key": r.key,
            "folder": str(r.path),
        }
        for r in records
    ]
    return write_report(content, out)


def _densities(summaries: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    rows = []
    for name, summary in summaries.items():
        seg = summary.get("segmentation", {})
        rows.append(
            {
                "movie": name,
                "rho_pi_b2": obstacle_density(seg),
                "D": _num(summary.get("D_half")),
                "D_sd": _num(summary.get("D_half_sd")),
                "alpha": _num(summary.get("alpha")),
                "alpha_sd": _num(summary.get("alpha_sd")),
                "l_c_over_L": _num(summary.get("l_c_over_L")),
                "v0": _num(summary.get("v0")),
            }
        )
    return pd.DataFrame(rows).sort_values("rho_pi_b2", kind="stable").reset_index(drop=True)


def _across_figures(
    per_movie: Mapping[str, Mapping[str, Any]],
    summaries: Mapping[str, Mapping[str, Any]],
    rho_c: float,
    numbers: list[Number],
) -> list[ReportFigure]:
    from rollers.analysis import linear_fit
    from rollers.analysis.plots import fig1e, fig2a, fig2b, fig2c, fig2d

    frame = _densities(summaries)
    order = list(frame["movie"])
    label = {row.movie: f"{row.movie} (ρπb² = {row.rho_pi_b2:.2f})" for row in frame.itertuples()}
    curves = {
        kind: {label[n]: read_curve(per_movie[n]["analyze"].path, kind) for n in order}
        for kind in ("speed_pdf", "vacf", "msd")
    }
    section = "Across densities"
    v0 = float(frame["v0"].median())
    figures = [
        ReportFigure(
            section,
            "Speed PDF (Fig. 2a)",
            "Instantaneous speed distribution of each movie; dashed: median v0.",
            figure_png(
                fig2a({k: (d["v"], d["pdf"]) for k, d in curves["speed_pdf"].items()}, v0=v0)
            ),
        ),
        ReportFigure(
            section,
            "MSD (Fig. 2c)",
            "Mean squared displacement of each movie, with power laws of exponent 2, 1 and 0.",
            figure_png(fig2c(curves["msd"])),
        ),
    ]
    fit = None
    usable = frame.dropna(subset=["rho_pi_b2", "D"])
    if len(usable) >= 2 and usable["rho_pi_b2"].nunique() >= 2:
        fit = linear_fit(usable["rho_pi_b2"], usable["D"], usable["D_sd"])
        numbers.append(
            Number(
                "all",
                "dD_drho",
                "slope of D versus rho pi b^2",
                fit.slope,
                fit.slope_sd,
                "1/s",
                "linear fit (Fig. 2b)",
            )
        )
        numbers.append(
            Number(
                "all",
                "D_0",
                "D extrapolated to no posts",
                fit.intercept,
                fit.intercept_sd,
                "1/s",
                "linear fit (Fig. 2b)",
            )
        )
    figures.append(
        ReportFigure(
            section,
            "Angular diffusivity versus density (Fig. 2b)",
            "D = 1/t_half from the VACF (inset), error bars 1 sd (bootstrap over trajectories), "
            "dashed: linear fit.",
            figure_png(fig2b(frame, fit=fit, vacfs=curves["vacf"])),
        )
    )
    figures.append(
        ReportFigure(
            section,
            "MSD exponent versus density (Fig. 2d)",
            f"alpha from 7 windowed power-law fits, error bars 1 sd; vertical dashed line: "
            f"critical density rho_c pi b^2 = {rho_c:.2f} of the hard-core model; horizontal: "
            "alpha = 0.66 of the overlapping Lorentz gas.",
            figure_png(fig2d(frame, rho_c=rho_c)),
        )
    )
    figures.append(
        ReportFigure(
            section,
            "Largest cluster versus density (Fig. 1e)",
            f"Extent of the largest explored cluster over the window width; dashed: rho_c pi b^2 "
            f"= {rho_c:.2f}.",
            figure_png(fig1e(frame, rho_c=rho_c)),
        )
    )
    return figures


def _movie_figures(name: str, stages: Mapping[str, Any]) -> list[ReportFigure]:
    section = f"Movie {name}"
    folder = stages["analyze"].path / "figures"
    figures = []
    for stem, title, caption in SINGLE_MOVIE_FIGURES:
        path = folder / f"{stem}.png"
        if path.is_file():
            figures.append(ReportFigure(section, title, caption, path.read_bytes()))
    if "compare" in stages and (stages["compare"].path / "compare.png").is_file():
        compare = json.loads((stages["compare"].path / "compare.json").read_text())
        source = compare.get("model", {}).get("source", "")
        figures.append(
            ReportFigure(
                section,
                "Experiment beside the model",
                f"MSD, alpha(t), VACF and speed PDF of the movie (dots) and of the model at its "
                f"measured parameters (line; B l/v0 = 5 plus hard core; curves from: {source}).",
                (stages["compare"].path / "compare.png").read_bytes(),
                wide=True,
            )
        )
    return figures


def _num(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan
