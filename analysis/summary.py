"""One table in, the paper's numbers out: what ``rollers analyze`` computes and writes.

:func:`analyze_table` runs every statistic of the package on one trajectory table and keeps
the curves (for the figures, :func:`analysis.plots.analysis_figures`); :func:`summarize`
returns only the JSON-ready numbers.

Defaults that depend on the experiment come from the table, then from the obstacle
lattice, then from the reference experiment of docs/design.md section 2 (roller radius
a = 2.4 um, post radius b = 10 um, interaction range l = 2b); every default taken is
listed under ``"assumed"`` in the summary.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import rollers.analysis.drift as drift_module
from rollers.analysis.clusters import ClusterExtent, cluster_extent
from rollers.analysis.correlations import AngularDiffusivity, angular_diffusivity, msd_vacf
from rollers.analysis.density import isolated_obstacles, plateau_range, radial_density
from rollers.analysis.exponent import WindowedExponent, local_exponent, windowed_exponent
from rollers.analysis.kinematics import speed_pdf, typical_speed
from rollers.analysis.noise import localization_error
from rollers.analysis.table import physical_units, validate_table
from tqdm.auto import tqdm

from rollers.core import InputError, __version__, check_positive, reference
from rollers.core.jsonio import to_jsonable

# Reference experiment (docs/design.md section 2), in um.
ROLLER_RADIUS_UM = reference.ROLLER_RADIUS_UM
POST_RADIUS_UM = reference.POST_RADIUS_UM


@dataclass
class Analysis:
    """Everything :func:`analyze_table` measured: the summary and the curves behind it."""

    summary: dict[str, Any]
    speed_pdf: tuple[np.ndarray, np.ndarray]
    msd: pd.DataFrame
    vacf: pd.DataFrame
    alpha_t: pd.DataFrame
    diffusivity: AngularDiffusivity
    exponent: WindowedExponent
    clusters: ClusterExtent | None
    radial: pd.DataFrame | None = None
    obstacles: Any = None
    notes: list[str] = field(default_factory=list)


def analyze_table(
    table: pd.DataFrame,
    obstacles=None,
    *,
    radius: float | None = None,
    b: float | None = None,
    n_bootstrap: int = 200,
    seed: int = 0,
    lag_frames: int = 1,
    correct_localization_error: bool = True,
    subtract_drift: bool = False,
    progress: bool | None = False,
) -> Analysis:
    """Run every statistic on one table (Figs. 1-3 of the paper) and keep the curves.

    Parameters
    ----------
    table : DataFrame
        Trajectory table with uniform frames.
    obstacles : Lattice or array (n, 2), optional
        Post centres, in the table's length unit: enables the radial density (Fig. 1a)
        and the reduced density ``rho pi b^2``.
    radius : float, optional
        Roller radius ``a`` for the cluster extent (default: ``params["a"]``, else 2.4 um
        converted to the table's unit).
    b : float, optional
        Post radius for the reduced time ``v0 t / (2 b)`` of the windowed exponent and the
        radial-density range (default: the lattice's ``b``, ``params["b"]``, else 10 um).
    n_bootstrap, seed
        Bootstrap of D over trajectories.
    lag_frames : int
        Frames over which velocities are taken.
    correct_localization_error : bool
        Remove the static tracking error, estimated from the table itself
        (:func:`analysis.localization_error`), from the MSD and from the heading
        autocorrelation behind ``D`` (:mod:`analysis.noise`). It is reported as
        ``localization_error`` either way.
    subtract_drift : bool
        Remove the ensemble drift (:func:`analysis.drift.subtract_drift`) before every
        statistic. The drift is measured and reported (``summary["drift"]``) either way,
        with a warning when it is a noticeable part of the MSD and is not subtracted:
        rollers can move collectively, so subtracting is the user's choice.
    progress : bool or None
        Progress bars (None: only on a terminal).

    Returns
    -------
    Analysis
    """
    table = physical_units(validate_table(table))
    obstacles = _as_obstacles(obstacles, table)
    n_bootstrap = _count("n_bootstrap", n_bootstrap, 0)
    seed = _count("seed", seed, 0)
    lag_frames = _count("lag_frames", lag_frames, 1)
    for name, value in (("radius", radius), ("b", b)):
        if value is not None:
            check_positive(name, value)
    if not table.attrs["uniform"]:
        raise InputError(
            "rollers analyze needs uniformly spaced frames; this table is log-sampled "
            "(use analysis.msd_from_origin for its MSD)"
        )
    if len(table) < 3:
        raise InputError(f"the table has {len(table)} row(s): too few for any statistic")
    as_tracked = table
    if subtract_drift:
        table = drift_module.subtract_drift(table)
    assumed: list[str] = []
    unit = table.attrs["length_unit"]
    tunit = table.attrs["time_unit"]
    a = _length_default(table, radius, "a", ROLLER_RADIUS_UM, assumed, None)
    b = _length_default(table, b, "b", POST_RADIUS_UM, assumed, getattr(obstacles, "b", None))
    n_steps = 5 + (obstacles is not None)
    bar = tqdm(
        total=n_steps,
        desc="analyze",
        unit="step",
        disable=(not progress) if progress is not None else None,
    )

    def step(done, following=None):
        bar.update(1)
        if following:
            bar.set_postfix_str(following)

    bar.set_postfix_str("speed")
    pdf = speed_pdf(table, lag_frames=lag_frames)
    v0 = typical_speed(pdf)
    step("speed", "MSD+VACF")
    sigma = _localization_error(table)
    noise = sigma if correct_localization_error and sigma > 0 else None
    msd_frame, vacf_frame = msd_vacf(
        table, lag_frames=lag_frames, localization_error=noise, progress=progress
    )
    drift = drift_module.drift_summary(
        as_tracked,
        None if subtract_drift else msd_frame,
        subtracted=bool(subtract_drift),
    )
    if drift.noticeable and not subtract_drift:
        warnings.warn(
            f"the ensemble drift ({drift.speed:.3g} {unit}/{tunit}, {drift.total:.3g} {unit} "
            f"in all) makes {drift.fraction_of_msd:.0%} of the MSD at {drift.lag:.3g} {tunit}; "
            "if it is an artefact (stage, flow) and not collective motion, subtract it "
            "(rollers analyze --subtract-drift; [analysis] subtract_drift = true in the "
            "experiment TOML; subtract_drift=True in Python)",
            UserWarning,
            stacklevel=2,
        )
    step("MSD+VACF", "D (bootstrap)")
    diff = angular_diffusivity(
        table, n_bootstrap=n_bootstrap, seed=seed, lag_frames=lag_frames, localization_error=noise
    )
    step("D", "alpha")
    t = msd_frame["t"].to_numpy()
    m = msd_frame["msd"].to_numpy()
    alpha_t = pd.DataFrame({"t": t, "alpha": local_exponent(t, m)})
    alpha_t.attrs = dict(msd_frame.attrs)
    exponent, width_note = _windowed(t, m, v0, b)
    if width_note:
        assumed.append(width_note)
    step("alpha", "clusters")
    clusters = None
    if a is not None:
        window = table.attrs.get("window") or getattr(obstacles, "window", None)
        if window is None:
            assumed.append(
                "L: no observation window in the table or the lattice; L is the width of "
                "the positions' bounding box"
            )
        clusters = cluster_extent(table, a, window=window)
    step("clusters", "radial density" if obstacles is not None else None)
    radial = None
    l_range = math.nan
    used = 0
    if obstacles is not None:
        radial, l_range, used, note = _radial(table, obstacles, b)
        if note:
            assumed.append(note)
        step("radial")
    bar.close()

    summary: dict[str, Any] = {
        "version": __version__,
        "source": table.attrs.get("source"),
        "units": {
            "length": unit,
            "time": tunit,
            "speed": unit_ratio(unit, tunit),
            "D": unit_ratio("1", tunit),
            "msd": f"{unit}^2",
        },
        "dt": float(table.attrs["dt"]),
        "counts": _counts(table, msd_frame),
        "v0": v0,
        "localization_error": sigma,
        "localization_error_corrected": noise is not None,
        "D_half": diff.D_half,
        "D_half_sd": diff.D_half_sd,
        "D_fit": diff.D_fit,
        "D_fit_sd": diff.D_fit_sd,
        "t_half": diff.t_half,
        "n_bootstrap": diff.n_bootstrap,
        "alpha": exponent.alpha,
        "alpha_sd": exponent.alpha_sd,
        "alpha_windows": {
            "reduced_time": "v0 t / (2 b)",
            "b": b,
            "start": exponent.start,
            "width": exponent.width,
            "fitted": int(exponent.windows["alpha"].notna().sum()),
            "windows": exponent.windows.to_dict(orient="list"),
        },
        "drift": drift.as_dict(),
        "l_c": clusters.l_c if clusters else None,
        "L": clusters.L if clusters else None,
        "l_c_over_L": clusters.l_c_over_L if clusters else None,
        "cluster_radius_a": a,
        "n_clusters": clusters.n_components if clusters else None,
        "assumed": assumed,
    }
    if obstacles is not None:
        summary["obstacles"] = _describe_obstacles(obstacles, b)
        summary["radial_range_l"] = l_range
        summary["radial_isolated_obstacles"] = used
    return Analysis(
        summary=to_jsonable(summary),
        speed_pdf=pdf,
        msd=msd_frame,
        vacf=vacf_frame,
        alpha_t=alpha_t,
        diffusivity=diff,
        exponent=exponent,
        clusters=clusters,
        radial=radial,
        obstacles=obstacles,
        notes=assumed,
    )


def summarize(table: pd.DataFrame, obstacles=None, **kwargs) -> dict[str, Any]:
    """The numbers of ``summary.json`` for one table (see :func:`analyze_table`).

    Keys: ``v0``; ``localization_error`` (static error per coordinate, length unit) and
    ``localization_error_corrected`` (whether MSD and D have it removed);
    ``D_half``, ``D_fit`` and their bootstrap ``*_sd``; ``t_half``;
    ``alpha``, ``alpha_sd`` and the windows used; ``l_c``, ``L``, ``l_c_over_L``;
    ``counts`` (rows, particles, frames, missing frames, pairs); ``units``; ``drift``
    (the ensemble drift, :func:`analysis.drift.drift_summary`: velocity, total
    displacement, share of the MSD, whether noticeable and whether subtracted); with obstacles,
    their description and the radial-density range ``radial_range_l``; ``assumed`` lists
    the defaults taken. NaN becomes null.
    """
    return analyze_table(table, obstacles, **kwargs).summary


def unit_ratio(numerator: str, denominator: str) -> str:
    """``"um/s"``, but ``"l/(l/v0)"`` where the denominator is itself a ratio (not l/l/v0)."""
    return f"{numerator}/({denominator})" if "/" in denominator else f"{numerator}/{denominator}"


def _count(name: str, value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
    if value < low:
        raise InputError(f"{name} must be an integer >= {low}, got {value}")
    return int(value)


def _as_obstacles(obstacles, table: pd.DataFrame):
    """A Lattice or an (n, 2) array of centres; a path is read as a lattice file."""
    if obstacles is None:
        return None
    if isinstance(obstacles, str | os.PathLike):
        from rollers.lattice import load_lattice

        name = os.fspath(obstacles)
        try:
            obstacles = load_lattice(name)
        except InputError:
            raise
        except (KeyError, ValueError, TypeError) as error:
            raise InputError(f"obstacles {name}: not a lattice file ({error})") from None
        if obstacles.length_unit != table.attrs["length_unit"]:
            raise InputError(
                f"obstacles {name}: lattice is in {obstacles.length_unit!r}, the table in "
                f"{table.attrs['length_unit']!r}"
            )
    if hasattr(obstacles, "centers"):
        centers = obstacles.centers
    else:
        try:
            centers = np.asarray(obstacles, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(
                "obstacles must be a Lattice, an (n, 2) array of post centres or the path "
                f"of a lattice file, got {type(obstacles).__name__}"
            ) from None
        if centers.ndim != 2 or centers.shape[1] != 2:
            raise InputError(
                f"obstacles must be an (n, 2) array of post centres, got shape {centers.shape}"
            )
    if len(centers) == 0:
        raise InputError("obstacles: the lattice holds no posts (0 centres)")
    return obstacles


def _localization_error(table: pd.DataFrame) -> float:
    try:
        return localization_error(table)
    except InputError:  # no trajectory with 5 consecutive frames
        return math.nan


def _length_default(table, given, name, reference_um, assumed, from_lattice):
    if given is not None:
        return float(given)
    if from_lattice is not None:
        return float(from_lattice)
    params = table.attrs.get("params") or {}
    if isinstance(params.get(name), int | float):
        return float(params[name])
    unit = table.attrs["length_unit"]
    if unit == "um":
        value = reference_um
    elif unit == "px" and table.attrs.get("pixel_size"):
        value = reference_um / float(table.attrs["pixel_size"])
    elif unit == "l":
        value = reference_um / (2 * POST_RADIUS_UM)  # l = 2b = 20 um
    else:
        assumed.append(f"{name}: unknown (pixel size missing); skipped what needs it")
        return None
    assumed.append(f"{name} = {value:g} {unit} (reference experiment, docs/design.md section 2)")
    return value


def _windowed(t, m, v0, b):
    if b is None or not (v0 > 0):
        return windowed_exponent([1.0], [1.0], 1.0, 1.0), "alpha: no post radius b"
    # Fit where the statistics are good: lags up to half of the longest.
    usable = v0 * t.max() / 2 / (2 * b)
    start, width, n = 10.0, 50.0, 7
    note = None
    if start + n * width > usable:
        if usable > 2 * start:
            width = (usable - start) / n
        else:
            start = usable / 4
            width = (usable - start) / n
        note = (
            f"alpha: the paper's windows (7 x 50 in v0 t/(2b) from 10) exceed the data "
            f"(good statistics up to {usable:.3g}); used 7 x {width:.3g} from {start:.3g}"
        )
    return windowed_exponent(t, m, v0, b, n_windows=n, width=width, start=start), note


def _radial(table, obstacles, b):
    if b is None:
        raise InputError("the radial density needs the post radius b (give it)")
    r_max = 5.0 * b
    centers = np.asarray(getattr(obstacles, "centers", obstacles), dtype=np.float64)
    isolated = isolated_obstacles(centers, 2 * r_max)
    note = None
    if not isolated.any():
        isolated[:] = True
        note = f"radial density: no post is isolated (nothing within {2 * r_max:g}); used all"
    window = table.attrs.get("window") or getattr(obstacles, "window", None)
    frame = radial_density(table, centers[isolated], r_max, bins=50, window=window)
    return frame, plateau_range(frame), int(isolated.sum()), note


def _describe_obstacles(obstacles, b):
    if hasattr(obstacles, "describe"):
        return obstacles.describe()
    centers = np.asarray(obstacles, dtype=np.float64).reshape(-1, 2)
    return {"n": len(centers), "b": b}


def _counts(table: pd.DataFrame, msd_frame: pd.DataFrame) -> dict[str, int]:
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    starts = np.r_[0, np.flatnonzero(np.diff(particle)) + 1]
    stops = np.r_[starts[1:], len(particle)]
    spans = frame[stops - 1] - frame[starts] + 1
    return {
        "rows": len(table),
        "particles": len(starts),
        "frames": int(frame.max() - frame.min() + 1),
        "missing_frames": int(spans.sum() - len(table)),
        "longest_trajectory_frames": int(spans.max()),
        "msd_pairs_lag1": int(msd_frame.loc[msd_frame["lag_frames"] == 1, "n_pairs"].sum()),
    }
