"""Bundled reference curves (paper Figs. 3-5) and their rescaling to an experiment.

The curves in ``data/reference/<study>.parquet`` are MSD and alpha(t) of the model (paper
eqs. 1-2) pooled over the seeds of a committed sweep config (``configs/<study>.toml``),
in reduced units: length ``l`` (interaction range), time ``l / v0``, density
``rho pi l^2``, hard core ``b`` in ``l``. The config text, units and pooled parameter
columns are in the file's metadata. :func:`load_reference` rescales them to an
experiment's ``l``, ``v0`` (and post radius ``b``), so that an experimental MSD can be laid
over them with no further unit juggling.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import pandas as pd
from rollers.simulate.sweep.config import SweepConfig, expand_tasks, load_config
from rollers.simulate.sweep.results import collect_results
from rollers.simulate.sweep.studies import combine_estimators, point_columns, pool_curves

from rollers.core import InputError, __version__, check_positive, data_path
from rollers.core.parquet import read_parquet, write_parquet

REFERENCE_DIR = data_path("reference")
_META_KEY = b"rollers_reference"


def write_reference(
    config: str | os.PathLike[str] | SweepConfig,
    sweep_dir: str | os.PathLike[str],
    dest: str | os.PathLike[str] | None = None,
) -> Path:
    """Pool a finished sweep into a reference-curve file (atomic write).

    Parameters
    ----------
    config : path or SweepConfig
        The sweep's config; its tasks must all be finished in ``sweep_dir``.
    sweep_dir : path-like
        Output folder of :func:`simulate.sweep.run_sweep`.
    dest : path-like, optional
        Default ``data/reference/<config name>.parquet``.

    Returns
    -------
    Path
        The file written.
    """
    cfg = load_config(config)
    task_ids = [t.task_id for t in expand_tasks(cfg)]
    curves, summaries = collect_results(sweep_dir, task_ids)
    time_averaged = "msd_dt" in cfg.params
    # One curve per point: from the origin below msd_dt, averaged over time origins above.
    curves = combine_estimators(curves)
    by = point_columns(curves)
    pooled = pool_curves(curves, by)
    meta = {
        "study": cfg.name,
        "description": cfg.description,
        "config_source": cfg.source,
        "config_text": cfg.text,
        "task": cfg.task,
        "point_columns": by,
        "n_tasks": len(task_ids),
        "task_wall_time_s": float(summaries["wall_time_s"].sum()),
        "length_unit": "l",
        "time_unit": "l/v0",
        "estimator": (
            f"MSD from the origin below t = {cfg.params['msd_dt']:g}, averaged over time "
            "origins (multiple-tau correlator in the engine) from there on"
            if time_averaged
            else "MSD from the origin"
        ),
        "version": __version__,
    }
    path = Path(dest) if dest is not None else REFERENCE_DIR / f"{cfg.name}.parquet"
    write_parquet(pooled, path, _META_KEY, meta, compression="zstd")
    return path


def list_references(folder: str | os.PathLike[str] | None = None) -> list[str]:
    """Names of the bundled studies (``fig3``, ``fig4``, ``fig5``...)."""
    folder = Path(folder) if folder is not None else REFERENCE_DIR
    return sorted(p.stem for p in folder.glob("*.parquet") if not p.name.startswith("."))


def read_reference(study: str, folder: str | os.PathLike[str] | None = None) -> pd.DataFrame:
    """The bundled curves of ``study`` in reduced units, metadata in ``attrs``."""
    folder = Path(folder) if folder is not None else REFERENCE_DIR
    path = folder / f"{study}.parquet"
    if not path.is_file():
        raise InputError(
            f"no reference curves {study!r} in {folder}; available: {list_references(folder)}"
        )
    curves, curves.attrs = read_parquet(path, _META_KEY, "reference-curve")
    return curves


def load_reference(
    study: str,
    *,
    l: float | None = None,
    v0: float | None = None,
    b: float | None = None,
    length_unit: str = "um",
    time_unit: str = "s",
    folder: str | os.PathLike[str] | None = None,
) -> pd.DataFrame:
    """Bundled curves of ``study`` rescaled to an experiment's ``l``, ``v0`` and ``b``.

    Parameters
    ----------
    study : str
        ``"fig3"`` (B l/v0 = 100), ``"fig4"`` (B l/v0 = 5) or ``"fig5"`` (B l/v0 = 5 with
        hard core), see :func:`list_references`.
    l : float, optional
        Interaction range in ``length_unit`` (paper: l ~ 2b, measured from the roller
        density around one post, Fig. 1a). Default ``2 b`` when ``b`` is given.
    v0 : float, optional
        Roller speed in ``length_unit / time_unit``. Required with ``l`` or ``b``.
    b : float, optional
        Post radius in ``length_unit``; adds ``rho_pi_b2``, the density in the
        experiment's own variable (paper Figs. 1-2: rho pi b^2).
    length_unit, time_unit : str
        Units of ``l``, ``b`` and ``v0`` (labels carried into ``attrs``).
    folder : path-like, optional
        Where the bundled files live (default ``data/reference``).

    Returns
    -------
    DataFrame
        The reduced point columns (``rho_pi_l2``, ``B``, hard core ``b``...), then ``rho``
        (obstacles per ``length_unit^2``), ``rho_pi_b2`` (with ``b``), ``hard_core``
        (hard-core radius in ``length_unit``, Fig. 5), ``t`` in ``time_unit``, ``msd`` and
        ``msd_sem`` in ``length_unit^2``, ``alpha``, ``alpha_sem`` (dimensionless), and
        ``t_reduced``. With neither ``l`` nor ``b`` the curves stay in reduced units.
    """
    curves = read_reference(study, folder).copy()
    meta = dict(curves.attrs)
    if l is None and b is None:
        scale_l, scale_v, units = 1.0, 1.0, ("l", "l/v0")
    else:
        if l is None:
            l = 2.0 * check_positive("b (post radius)", b)
        scale_l = check_positive("l (interaction range)", l)
        if v0 is None:
            raise InputError("load_reference: give v0 (roller speed) together with l or b")
        scale_v = check_positive("v0 (roller speed)", v0)
        units = (length_unit, time_unit)
    time_scale = scale_l / scale_v
    curves["t_reduced"] = curves["t"]
    curves["t"] = curves["t"] * time_scale
    for column in ("msd", "msd_sem"):
        if column in curves:
            curves[column] = curves[column] * scale_l**2
    if "rho_pi_l2" in curves:
        curves["rho"] = curves["rho_pi_l2"] / (math.pi * scale_l**2)
        if b is not None:
            post = check_positive("b (post radius)", b)
            curves["rho_pi_b2"] = curves["rho_pi_l2"] * (post / scale_l) ** 2
    if "b" in curves:
        curves["hard_core"] = curves["b"] * scale_l
    meta.update(
        {
            "length_unit": units[0],
            "time_unit": units[1],
            "l": scale_l,
            "v0": scale_v,
            "post_radius": b,
            "time_scale": time_scale,
        }
    )
    curves.attrs = meta
    return curves


def nearest_point(curves: pd.DataFrame, **targets: float) -> pd.DataFrame:
    """The curve of the bundled point nearest to ``targets`` (e.g. ``rho_pi_b2=0.5``).

    Distance is the sum of relative differences over the given columns.
    """
    for column in targets:
        if column not in curves:
            raise InputError(f"reference curves have no column {column!r}")
    by: list[str] = curves.attrs.get("point_columns", [])
    points = curves.drop_duplicates(by)[by + [c for c in targets if c not in by]]
    distance = sum(abs(points[c] - v) / max(abs(v), 1e-12) for c, v in targets.items())
    best = points.loc[distance.idxmin(), by]
    mask = (curves[by] == best).all(axis=1)
    return curves[mask].reset_index(drop=True)


def reference_meta(study: str, folder: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The metadata of a bundled study (config text, units, point columns...)."""
    return dict(read_reference(study, folder).attrs)
