"""The experiment beside the model at its own parameters (paper section "Origin of the
localization transition").

For the measured ``v0``, ``rho``, post radius ``b`` and interaction range ``l`` (from the
radial density, Fig. 1a), the matching model is ``B l/v0 = 5`` finite-range repulsion
plus a hard core of radius ``b`` with ``B_hc l/v0 = 100`` (paper Fig. 5), at the reduced
density ``rho pi l^2`` and hard core ``b / l``. Its curves come either from the bundled
reference curves (:mod:`simulate.reference_curves`, study ``fig5``: MSD and alpha(t)),
rescaled to the experiment's ``l`` and ``v0``, or from a simulation run on the spot
(:func:`simulate.simulate`, all four curves: MSD, alpha(t), VACF and speed PDF) analysed
by the same :mod:`analysis` functions as the experiment. Everything is returned in the
experiment's units (um, s).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from rollers.core import InputError
from rollers.core.jsonio import to_jsonable, write_json
from rollers.report import Number

#: The paper's model of the experiment (Fig. 5): B l/v0 = 5 plus a hard core.
B_EXPERIMENT = 5.0
B_HARD_CORE = 100.0
#: Bundled studies of that model (paper Fig. 5: b varied at rho pi l^2 = 2.05), best first.
REFERENCE_STUDIES = ("fig5", "fig5_reduced")
#: Relative mismatch of the hard-core density beyond which the report warns.
REFERENCE_TOLERANCE = 0.2


@dataclass(frozen=True)
class ModelMatch:
    """The model parameters matching a measured experiment, in both unit systems.

    Attributes
    ----------
    v0 : float
        Typical speed, um/s.
    l : float
        Interaction range, um (radial-density plateau, else 2 b).
    b : float
        Post radius (hard core), um.
    rho_pi_b2 : float
        Measured reduced density rho pi b^2.
    rho_pi_l2 : float
        The model's reduced density rho pi l^2.
    b_over_l : float
        The model's hard-core radius in units of l.
    B, B_hc : float
        Torque strengths B l/v0 and B_hc l/v0.
    D : float
        The measured angular diffusivity, 1/s (reported; the paper's model has no noise).
    l_source : str
        "radial density" or "2 b (radial density not measured)".
    """

    v0: float
    l: float
    b: float
    rho_pi_b2: float
    rho_pi_l2: float
    b_over_l: float
    B: float = B_EXPERIMENT
    B_hc: float = B_HARD_CORE
    D: float = math.nan
    l_source: str = "radial density"

    @property
    def time_unit_s(self) -> float:
        """The model's time unit l/v0 in seconds."""
        return self.l / self.v0


def obstacle_density(segmentation: Mapping[str, Any]) -> float:
    """rho pi b^2 as the pipeline reports it (see rollers.pipeline.analysis_adapter)."""
    from rollers.pipeline.analysis_adapter import obstacle_density as density

    return density(segmentation)


def match_model(summary: Mapping[str, Any], post_radius_um: float) -> ModelMatch:
    """Model parameters for one movie's analysis summary (see :mod:`rollers.pipeline`).

    Parameters
    ----------
    summary : mapping
        ``summary.json`` of the analysis stage (``v0``, ``D_half``, ``radial_range_l``,
        ``segmentation.rho_pi_b2_covered`` or ``rho_pi_b2_count``, ``segmentation.b_um``).
    post_radius_um : float
        Post radius given in the experiment description (used if not fitted).
    """
    v0 = _finite(summary.get("v0"))
    if not (v0 > 0):
        raise InputError("cannot match the model: the typical speed v0 was not measured")
    segmentation = summary.get("segmentation", {})
    b = _finite(segmentation.get("b_um"))
    b = b if b > 0 else float(post_radius_um)
    rho_pi_b2 = obstacle_density(segmentation)
    if not (rho_pi_b2 >= 0):
        raise InputError("cannot match the model: the obstacle density was not measured")
    l_measured = _finite(summary.get("radial_range_l"))
    # The plateau is only meaningful around isolated posts (the analysis says when it had
    # to use all of them); the hard core must sit inside the interaction disc (b < l).
    isolated = not any("no post is isolated" in note for note in summary.get("assumed", []))
    if isolated and l_measured > b:
        l, source = l_measured, "radial density"
    else:
        l, source = 2.0 * b, "2 b (radial-density plateau not measured)"
    return ModelMatch(
        v0=v0,
        l=l,
        b=b,
        rho_pi_b2=rho_pi_b2,
        rho_pi_l2=rho_pi_b2 * (l / b) ** 2,
        b_over_l=b / l,
        D=_finite(summary.get("D_half")),
        l_source=source,
    )


def reference_model_curves(match: ModelMatch) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """MSD and alpha(t) of the bundled study nearest to ``match``, in um and s.

    Returns
    -------
    curves : dict
        ``msd`` (t, msd, msd_sem) and ``alpha_t`` (t, alpha, alpha_sem).
    info : dict
        The study and the bundled point used (its rho pi b^2, rho pi l^2, b/l).
    """
    from rollers.simulate.reference_curves import list_references, load_reference

    available = [study for study in REFERENCE_STUDIES if study in list_references()]
    if not available:
        raise InputError(
            f"no bundled reference curves {list(REFERENCE_STUDIES)} in data/reference "
            "(use --compare simulate to simulate the matching model on the spot)"
        )
    study = available[0]
    curves = load_reference(study, l=match.l, v0=match.v0, b=match.b)
    point = _nearest_hard_core_point(curves, match)
    by = curves.attrs.get("point_columns", [])
    used = float(point["phi_hard_core"].iloc[0])
    info = {
        "source": "reference",
        "study": study,
        "point": {c: to_jsonable(point[c].iloc[0]) for c in by if c in point},
        "hard_core_rho_pi_b2_used": used,
        "warnings": [],
    }
    if abs(used - match.rho_pi_b2) > REFERENCE_TOLERANCE * max(match.rho_pi_b2, 1e-9):
        info["warnings"].append(
            f"the nearest bundled curve ({study}) has hard-core density rho pi b^2 = "
            f"{used:.3g}, the movie {match.rho_pi_b2:.3g}: use --compare simulate for the "
            "model at the movie's own density"
        )
    msd = point[["t", "msd"] + (["msd_sem"] if "msd_sem" in point else [])]
    alpha = point[["t", "alpha"] + (["alpha_sem"] if "alpha_sem" in point else [])]
    return {"msd": msd.reset_index(drop=True), "alpha_t": alpha.reset_index(drop=True)}, info


def _nearest_hard_core_point(curves: pd.DataFrame, match: ModelMatch) -> pd.DataFrame:
    """The bundled curve whose hard-core density rho pi b^2 (b the model's own hard core)
    is nearest the experiment's; ties broken by rho pi l^2.

    Localisation is set by the hard cores alone (paper, last section), so the model's
    ``rho_pi_l2 * b**2`` (b in l) is matched to the measured rho pi b^2 first.
    """
    by = curves.attrs.get("point_columns", [])
    if "b" not in curves or "rho_pi_l2" not in curves:
        raise InputError("reference curves: need 'b' and 'rho_pi_l2' columns")
    curves = curves.assign(phi_hard_core=curves["rho_pi_l2"] * curves["b"] ** 2)
    points = curves.drop_duplicates(by)
    target = max(match.rho_pi_b2, 1e-9)
    distance = (points["phi_hard_core"] - target).abs() / target + 0.1 * (
        points["rho_pi_l2"] - match.rho_pi_l2
    ).abs() / max(match.rho_pi_l2, 1e-9)
    best = points.loc[distance.idxmin(), by]
    return curves[(curves[by] == best).all(axis=1)].reset_index(drop=True)


def simulated_model_curves(
    match: ModelMatch,
    duration_s: float,
    dt_s: float,
    *,
    n_particles: int = 200,
    n_realizations: int = 2,
    box_l: float = 40.0,
    seed: int = 0,
    progress: bool = False,
) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """Simulate the matching model for the movie's duration; its curves in um and s.

    The simulated table goes through the same :mod:`analysis` functions as the
    experiment (speed PDF, MSD, VACF, local exponent) at the movie's frame interval.
    """
    from rollers.analysis import local_exponent, make_table, msd_vacf, speed_pdf, typical_speed
    from rollers.simulate import SimParams, simulate

    tau = match.time_unit_s
    n_out = max(2, round(duration_s / dt_s))
    stride = max(1, n_out // 3000)  # cap the output size; keep the movie's sampling if small
    params = SimParams(
        B=match.B,
        rho_pi_l2=match.rho_pi_l2,
        b=min(1.0, match.b_over_l),
        B_hc=match.B_hc,
        D=0.0,
        box=box_l,
        n_particles=int(n_particles),
        n_realizations=int(n_realizations),
        t_max=duration_s / tau,
        dt_out=dt_s * stride / tau,
        seed=int(seed),
    )
    table = simulate(params, progress=progress)
    physical = table[["particle", "frame", "x", "y"]].copy()
    physical[["x", "y"]] *= match.l
    physical = make_table(
        physical,
        length_unit="um",
        time_unit="s",
        dt=params.dt_out * tau,
        source="simulate",
        params=params.to_dict(),
    )
    centers, density = speed_pdf(physical)
    msd, vacf = msd_vacf(physical)
    t = msd["t"].to_numpy()
    curves = {
        "speed_pdf": pd.DataFrame({"v": centers, "pdf": density}),
        "msd": msd,
        "vacf": vacf,
        "alpha_t": pd.DataFrame({"t": t, "alpha": local_exponent(t, msd["msd"].to_numpy())}),
    }
    info = {
        "source": "simulate",
        "params": params.to_dict(),
        "v0_model": typical_speed((centers, density)),
    }
    return curves, info


def compare_to_folder(
    analyze_folder: Path,
    folder: Path,
    *,
    settings: Mapping[str, Any],
    progress: bool = True,
) -> dict[str, Any]:
    """The compare stage: model curves, overlay figure and numbers for one movie."""
    from rollers.pipeline.analysis_adapter import read_curve

    analyze_folder = Path(analyze_folder)
    summary = json.loads((analyze_folder / "summary.json").read_text())
    name = json.loads((analyze_folder / "manifest.json").read_text()).get("label", "")
    match = match_model(summary, summary.get("alpha_windows", {}).get("b") or 10.0)
    experiment = {c: read_curve(analyze_folder, c) for c in ("speed_pdf", "msd", "vacf", "alpha_t")}
    experiment = _well_sampled(experiment)
    source = settings.get("source", "reference")
    warnings: list[str] = []
    if source == "reference":
        try:
            model, info = reference_model_curves(match)
            warnings.extend(info.pop("warnings", []))
        except InputError as error:
            warnings.append(f"{error}; simulated the model on the spot instead")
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
            "model VACF: not in the bundled curves\n(--compare simulate)",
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
    from rollers.analysis import windowed_exponent

    windows = summary.get("alpha_windows", {})
    start, width = windows.get("start"), windows.get("width")
    if start is None or width is None:
        return {"alpha": None, "alpha_sd": None}
    fit = windowed_exponent(
        msd["t"].to_numpy(), msd["msd"].to_numpy(), match.v0, match.b, width=width, start=start
    )
    return {"alpha": to_jsonable(fit.alpha), "alpha_sd": to_jsonable(fit.alpha_sd)}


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
