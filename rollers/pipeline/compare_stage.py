"""The compare stage: one movie's curves beside the matched model, with its figure and numbers.

The physics (which model matches the measured numbers, its curves from the bundled
reference or a simulation) is :mod:`rollers.simulate.matching`; this module reads the
analysis stage's summary, asks for the model curves from the source requested, and writes
``compare.json``, ``numbers.json``, the model curves and the overlay figure. A requested
source that cannot serve is an error (:class:`rollers.simulate.matching.ReferenceUnavailable`)
unless a fallback was asked for (``[compare] fallback = "simulate"``, the commands'
``--fallback-simulate``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import pandas as pd

from rollers.core.jsonio import write_json
from rollers.pipeline.analysis_adapter import obstacle_density, read_curve
from rollers.report import Number
from rollers.simulate.matching import (
    ModelMatch,
    ReferenceUnavailable,
    match_model,
    model_alpha,
    reference_model_curves,
    simulated_model_curves,
)


def match_from_summary(summary: Mapping[str, Any], post_radius_um: float) -> ModelMatch:
    """:func:`rollers.simulate.matching.match_model` at one movie's analysis summary.

    Parameters
    ----------
    summary : mapping
        ``summary.json`` of the analysis stage (``v0``, ``D_half``, ``radial_range_l``,
        ``assumed``, ``segmentation.rho_pi_b2_covered`` or ``rho_pi_b2_count``,
        ``segmentation.b_um``).
    post_radius_um : float
        Post radius given in the experiment description (used if not fitted).
    """
    segmentation = summary.get("segmentation", {})
    b = _finite(segmentation.get("b_um"))
    # The plateau is only meaningful around isolated posts (the analysis says when it had
    # to use all of them).
    isolated = not any("no post is isolated" in note for note in summary.get("assumed", []))
    return match_model(
        v0_um_s=_finite(summary.get("v0")),
        rho_pi_b2=obstacle_density(segmentation),
        b_um=b if b > 0 else float(post_radius_um),
        l_um=_finite(summary.get("radial_range_l")) if isolated else None,
        D=_finite(summary.get("D_half")),
    )


def compare_to_folder(
    analyze_folder: Path,
    folder: Path,
    *,
    settings: Mapping[str, Any],
    progress: bool = True,
) -> dict[str, Any]:
    """The compare stage: model curves, overlay figure and numbers for one movie."""
    analyze_folder = Path(analyze_folder)
    summary = json.loads((analyze_folder / "summary.json").read_text())
    name = json.loads((analyze_folder / "manifest.json").read_text()).get("label", "")
    match = match_from_summary(summary, summary.get("alpha_windows", {}).get("b") or 10.0)
    experiment = {c: read_curve(analyze_folder, c) for c in ("speed_pdf", "msd", "vacf", "alpha_t")}
    experiment = _well_sampled(experiment)
    source = settings.get("source", "reference")
    warnings: list[str] = []
    if source == "reference":
        try:
            model, info = reference_model_curves(match)
            warnings.extend(info.pop("warnings", []))
        except ReferenceUnavailable as error:
            if settings.get("fallback") != "simulate":
                raise
            warnings.append(f"{error}; simulated the model on the spot instead, as asked")
            source = "simulate"
    if source == "simulate":
        duration, dt = _duration(experiment["msd"], summary)
        model, info = simulated_model_curves(
            match,
            settings.get("t_max", duration),
            dt,
            n_particles=settings.get("n_particles", 200),
            n_realizations=settings.get("n_realizations", 2),
            seed=settings.get("seed", 0),
            progress=progress,
        )
    for key, frame in model.items():
        frame.to_parquet(folder / f"model_{key}.parquet", index=False)
    alpha_model = _model_alpha(model["msd"], summary, match)
    record = {
        "match": asdict(match),
        "model": info,
        "alpha_model": alpha_model,
        "warnings": warnings,
    }
    write_json(folder / "compare.json", record)
    numbers = _numbers(name, match, alpha_model, info)
    write_json(folder / "numbers.json", [n.__dict__ for n in numbers])
    figure = overlay_figure(experiment, model, match, title=name)
    from rollers.report import figure_png

    (folder / "compare.png").write_bytes(figure_png(figure))
    return {"source": info["source"], "alpha_model": alpha_model["alpha"]}


def overlay_figure(
    experiment: Mapping[str, pd.DataFrame | None],
    model: Mapping[str, pd.DataFrame],
    match: ModelMatch,
    title: str = "",
) -> Any:
    """Four panels, experiment (dots) over model (line): MSD, alpha(t), VACF, speed PDF."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(9.6, 7.0), layout="constrained")
    axes = figure.subplots(2, 2)
    label = f"model B l/v0 = {match.B:g} + hard core b/l = {match.b_over_l:.2f}"
    _panel_msd(axes[0, 0], experiment.get("msd"), model.get("msd"), label)
    _panel_alpha(axes[0, 1], experiment.get("alpha_t"), model.get("alpha_t"))
    _panel_vacf(axes[1, 0], experiment.get("vacf"), model.get("vacf"))
    _panel_speed(axes[1, 1], experiment.get("speed_pdf"), model.get("speed_pdf"), match.v0)
    figure.suptitle(
        f"{title}: rho pi b^2 = {match.rho_pi_b2:.3g}, l = {match.l:.3g} um, "
        f"v0 = {match.v0:.3g} um/s",
        fontsize="medium",
    )
    return figure


def _well_sampled(curves: dict[str, pd.DataFrame | None], min_pairs: int = 50) -> dict:
    """Drop the lags averaged over fewer than ``min_pairs`` pairs (noise, not physics)."""
    msd = curves.get("msd")
    if msd is None or "n_pairs" not in msd:
        return curves
    t_max = float(msd.loc[msd["n_pairs"] >= min_pairs, "t"].max())
    trimmed = dict(curves)
    for key in ("msd", "vacf", "alpha_t"):
        frame = curves.get(key)
        if frame is not None:
            trimmed[key] = frame[frame["t"] <= t_max].reset_index(drop=True)
    return trimmed


def _panel_msd(ax, exp, mod, label) -> None:
    if exp is not None:
        ok = (exp["t"] > 0) & (exp["msd"] > 0)
        ax.loglog(exp["t"][ok], exp["msd"][ok], "o", ms=2.5, label="experiment")
    if mod is not None:
        ok = (mod["t"] > 0) & (mod["msd"] > 0)
        ax.loglog(mod["t"][ok], mod["msd"][ok], "-", lw=1.5, label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("MSD (um^2)")
    ax.legend(frameon=False, fontsize="x-small")


def _panel_alpha(ax, exp, mod) -> None:
    if exp is not None:
        ax.semilogx(exp["t"], exp["alpha"], "o", ms=2.5, label="experiment")
    if mod is not None:
        ax.semilogx(mod["t"], mod["alpha"], "-", lw=1.5, label="model")
    for level in (0, 1, 2):
        ax.axhline(level, c="0.8", lw=0.6, zorder=0)
    ax.set_ylim(-0.1, 2.1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("alpha(t)")


def _panel_vacf(ax, exp, mod) -> None:
    if exp is not None:
        ax.plot(exp["t"], exp["vacf"], "o", ms=2.5, label="experiment")
    if mod is not None:
        ax.plot(mod["t"], mod["vacf"], "-", lw=1.5, label="model")
    else:
        ax.text(
            0.5,
            0.9,
            "model VACF: not in the bundled curves\n(source 'simulate' has it)",
            transform=ax.transAxes,
            ha="center",
            va="top",
            fontsize="x-small",
        )
    ax.axhline(0, c="0.7", lw=0.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("VACF")


def _panel_speed(ax, exp, mod, v0) -> None:
    if exp is not None:
        ax.plot(exp["v"], exp["pdf"], "o", ms=2.5, label="experiment")
    if mod is not None:
        ax.plot(mod["v"], mod["pdf"], "-", lw=1.5, label="model")
    ax.axvline(v0, ls="--", c="0.4", lw=1)
    ax.set_xlim(0, 2 * v0)
    ax.set_xlabel("speed (um/s)")
    ax.set_ylabel("PDF")


def _model_alpha(msd: pd.DataFrame, summary: Mapping[str, Any], match: ModelMatch) -> dict:
    """alpha of the model in the same 7 windows of v0 t/(2b) as the experiment's."""
    windows = summary.get("alpha_windows", {})
    start, width = windows.get("start"), windows.get("width")
    if start is None or width is None:
        return {"alpha": None, "alpha_sd": None}
    return model_alpha(msd, match, start=start, width=width)


def _numbers(name: str, match: ModelMatch, alpha: Mapping[str, Any], info: Mapping) -> list:
    source = info.get("source", "")
    return [
        Number(
            name,
            "model_rho_pi_l2",
            "model density rho pi l^2",
            match.rho_pi_l2,
            None,
            "",
            "rho pi b^2 (l/b)^2 with the measured l",
        ),
        Number(
            name,
            "model_b_over_l",
            "model hard core b/l",
            match.b_over_l,
            None,
            "",
            f"l from the {match.l_source}",
        ),
        Number(
            name,
            "alpha_model",
            f"model alpha ({source}), same windows",
            _finite(alpha.get("alpha")),
            _finite_or_none(alpha.get("alpha_sd")),
            "",
            "B l/v0 = 5 + hard core, fitted like the experiment",
        ),
    ]


def _duration(msd: pd.DataFrame | None, summary: Mapping[str, Any]) -> tuple[float, float]:
    dt = float(summary.get("dt") or 0.01)
    frames = (summary.get("counts") or {}).get("longest_trajectory_frames") or 100
    return max(dt * float(frames), 10 * dt), dt


def _finite(value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return math.nan
    return number


def _finite_or_none(value: Any) -> float | None:
    number = _finite(value)
    return number if math.isfinite(number) else None


def with_fallback(experiment: Any, fallback: bool) -> Any:
    """``experiment`` whose ``[compare]`` falls back to a simulation where the requested
    source cannot serve (what the commands' ``--fallback-simulate`` asks for)."""
    if not fallback:
        return experiment
    return replace(experiment, compare={**experiment.compare, "fallback": "simulate"})


def compare_warnings(stages: list[Any]) -> list[tuple[str, str]]:
    """``(movie, warning)`` of every compare stage of a run (from its ``compare.json``)."""
    found = []
    for record in stages:
        if record.spec.stage != "compare":
            continue
        compare = json.loads((Path(record.path) / "compare.json").read_text())
        found.extend((record.spec.label, text) for text in compare.get("warnings", []))
    return found
