"""Linking features into trajectories (trackpy.link) and conversion to physical units.

The search range follows from the expected displacement per frame, ``v0 / fps`` in pixels
(about 1.1 px for the reference experiment, DESIGN.md section 2); ``memory`` bridges brief
losses (a roller crossing a bright post edge, a dim frame); a velocity predictor
(trackpy.predict.NearestVelocityPredict) keeps fast rollers at low frame rates linked with a
small search range. Stubs are removed with :func:`trackpy.filter_stubs`; the result is the
trajectory table of :mod:`analysis.table` in um and s.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd

from analysis.table import make_table
from rollers_core import InputError, check_positive

PREDICTORS = (None, "nearest_velocity")


def expected_step_px(v0_um_s: float, fps: float, pixel_size_um: float) -> float:
    """Expected displacement of a roller between frames, in px: ``v0 / fps / pixel``."""
    return (
        check_positive("v0_um_s", v0_um_s)
        / check_positive("fps", fps)
        / check_positive("pixel_size_um", pixel_size_um)
    )


def default_search_range(step_px: float, memory: int, predict: str | None) -> float:
    """Search range in px: room for the step over a gap of ``memory`` frames, plus noise.

    Without a predictor a roller lost for ``m`` frames reappears ``(m + 1) step`` away, so
    the range is ``(memory + 1) * step + 1 px`` capped to ``3 step + 1 px`` (beyond that
    brief losses are left to the predictor); with the predictor the prediction error is
    what matters, at worst a full reversal of the heading at a post (``2 step``), so the
    range is ``2 step + 1 px``.
    """
    if predict is None:
        return float(min(memory + 1, 3) * step_px + 1.0)
    return float(2.0 * step_px + 1.0)


def link_features(
    features: pd.DataFrame,
    *,
    pixel_size_um: float,
    fps: float,
    v0_um_s: float = 240.0,
    search_range_px: float | None = None,
    memory: int = 3,
    predict: str | None = None,
    min_length: int = 10,
    adaptive_stop: float | None = None,
    shape: tuple[int, int] | None = None,
    source: str | None = None,
    params: dict[str, Any] | None = None,
) -> pd.DataFrame:
    """Link located features into trajectories; return the trajectory table in um and s.

    Parameters
    ----------
    features : DataFrame
        trackpy-style features: ``x``, ``y`` (px), ``frame`` and detection columns.
    pixel_size_um, fps : float
        Calibration: um per px, frames per s.
    v0_um_s : float
        Expected roller speed, for the default search range (225-250 um/s in the
        reference experiment).
    search_range_px : float, optional
        trackpy's ``search_range`` in px; default :func:`default_search_range`.
    memory : int
        Frames a roller may vanish and still keep its label (trackpy's ``memory``).
    predict : {None, "nearest_velocity"}
        Velocity predictor (trackpy.predict.NearestVelocityPredict).
    min_length : int
        Trajectories with fewer frames are dropped (trackpy.filter_stubs); 1 keeps all.
    adaptive_stop : float, optional
        trackpy's ``adaptive_stop`` (px) for dense subnetworks.
    shape : (height, width), optional
        Frame shape: sets the table's ``window`` (the field of view, in um).
    source : str, optional
        Movie path, recorded in the metadata.
    params : dict, optional
        Detection parameters, recorded in the metadata beside the linking ones.

    Returns
    -------
    DataFrame
        Trajectory table (``length_unit="um"``, ``time_unit="s"``, ``dt = 1 / fps``,
        ``pixel_size``, ``fps``) with ``x``, ``y`` in um, ``x_px``, ``y_px`` in px, ``t`` in
        s and trackpy's detection columns; ``params`` holds every detection and linking
        parameter.
    """
    import trackpy

    for column in ("x", "y", "frame"):
        if column not in features:
            raise InputError(f"features need column '{column}' (trackpy's output)")
    if predict not in PREDICTORS:
        raise InputError(f"predict must be one of {list(PREDICTORS)}, got {predict!r}")
    memory = int(memory)
    if memory < 0 or int(min_length) < 1:
        raise InputError(f"memory must be >= 0 and min_length >= 1, got {memory}, {min_length}")
    step_px = expected_step_px(v0_um_s, fps, pixel_size_um)
    if search_range_px is None:
        search_range_px = default_search_range(step_px, memory, predict)
    search_range_px = check_positive("search_range_px", search_range_px)
    link_params = {
        "v0_um_s": float(v0_um_s),
        "expected_step_px": step_px,
        "search_range_px": search_range_px,
        "memory": memory,
        "predict": predict,
        "min_length": int(min_length),
        "adaptive_stop": adaptive_stop,
    }
    if len(features) == 0:
        warnings.warn(
            "no features to link: the trajectory table is empty", UserWarning, stacklevel=2
        )
        linked = features.assign(particle=pd.Series(dtype=np.int64))
    else:
        linked = _link(
            features.reset_index(drop=True), search_range_px, memory, predict, adaptive_stop
        )
        if int(min_length) > 1:
            linked = trackpy.filter_stubs(linked, int(min_length)).reset_index(drop=True)
    table = _to_physical(linked, pixel_size_um, fps)
    window = None
    if shape is not None:
        window = (
            -0.5 * pixel_size_um,
            (shape[1] - 0.5) * pixel_size_um,
            -0.5 * pixel_size_um,
            (shape[0] - 0.5) * pixel_size_um,
        )
    all_params = {"detection": dict(params or {}), "linking": link_params}
    return make_table(
        table,
        length_unit="um",
        time_unit="s",
        dt=1.0 / fps,
        pixel_size=pixel_size_um,
        fps=fps,
        window=window,
        source=source,
        params=all_params,
    )


def _link(features, search_range, memory, predict, adaptive_stop) -> pd.DataFrame:
    import trackpy

    options: dict[str, Any] = {"memory": memory, "pos_columns": ["x", "y"]}
    if adaptive_stop is not None:
        options["adaptive_stop"] = float(adaptive_stop)
    trackpy.quiet()
    try:
        if predict == "nearest_velocity":
            predictor = trackpy.predict.NearestVelocityPredict()
            return predictor.link_df(features, search_range, **options)
        return trackpy.link(features, search_range, **options)
    except trackpy.SubnetOversizeException as error:
        raise InputError(
            f"linking failed: too many candidate links ({error}); lower search_range_px "
            "or set adaptive_stop (e.g. 0.5 px)"
        ) from None


def _to_physical(linked: pd.DataFrame, pixel_size_um: float, fps: float) -> pd.DataFrame:
    table = linked.rename(columns={"x": "x_px", "y": "y_px"})
    table["x"] = table["x_px"] * pixel_size_um
    table["y"] = table["y_px"] * pixel_size_um
    table["t"] = table["frame"].to_numpy(dtype=np.float64) / fps
    first = ["particle", "frame", "t", "x", "y", "x_px", "y_px"]
    return table[first + [c for c in table.columns if c not in first]]
