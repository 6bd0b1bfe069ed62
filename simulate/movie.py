"""Synthetic fluorescence movies of rollers among posts, with the truth beside them.

:func:`render_movie` turns a trajectory table (um, s) and a :class:`rollers.lattice.Lattice`
into the frames a fluorescence camera would record: each roller a blurred bright disc of
radius ``a`` (per-roller brightness spread), motion blur over the exposure (sub-frame
sampling), a background with a linear illumination gradient, the posts as faint discs of
radius ``b``, Poisson shot noise plus Gaussian read noise at a chosen signal-to-noise
ratio, and rollers entering and leaving the field. What the sample looks like is an
:class:`~rollers.simulate.camera.Optics`, how it is recorded a
:class:`~rollers.simulate.camera.Camera`. Frames stream to a TIFF stack (BigTIFF when
large) or to an AVI/MP4 file one at a time, so memory does not grow with the movie length.

The rollers to render come from anywhere: a tracked or simulated table,
:func:`rollers.simulate.simulated_motion.simulated_motion` (the paper's model) or
:func:`rollers.simulate.roller_motion.roller_motion` (simple reflecting rollers); both are
also importable from here.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rollers.analysis.table import frame_times, make_table, validate_table
from rollers.lattice.core import Lattice
from rollers.simulate.camera import (
    BIGTIFF_BYTES,
    MOVIE_SUFFIXES,
    Camera,
    Optics,
    expose,
    gain_for,
    illumination,
    paint_discs,
    split_settings,
    write_frames,
)
from rollers.simulate.roller_motion import movie_lattice, roller_motion
from rollers.simulate.simulated_motion import SimulatedMotion, periodic_posts, simulated_motion
from tqdm.auto import tqdm

from rollers.core import InputError, check_positive


def render_movie(
    table: pd.DataFrame,
    lattice: Lattice | None,
    path: str | os.PathLike[str],
    *,
    pixel_size_um: float,
    fps: float,
    shape: tuple[int, int],
    camera: Camera | None = None,
    optics: Optics | None = None,
    seed: int | np.random.Generator | None = None,
    progress: bool = True,
    **settings: Any,
) -> pd.DataFrame:
    """Render a trajectory table and a post lattice into a movie; return the truth.

    Parameters
    ----------
    table : DataFrame
        Trajectory table (``analysis.table``) in ``um`` (or ``px``) and ``s`` (or
        ``frame``). Movie frame ``k`` is at time ``t0 + k / fps`` with ``t0`` the earliest
        time of the table; positions are interpolated linearly in time, so the table may be
        sampled at ``fps`` or finer. Field pixel ``(i, j)`` is centred at
        ``x = j * pixel_size_um``, ``y = i * pixel_size_um``: rollers outside
        ``[0, W) x [0, H)`` are outside the field (partly drawn at the border).
    lattice : Lattice or None
        Posts, in ``um`` (or ``px``), drawn as faint discs of radius ``lattice.b``
        (``lattice.l`` without a hard core). None for no posts.
    path : path-like
        ``.tif``/``.tiff`` (multi-page TIFF, BigTIFF beyond 2 GiB), ``.avi`` (MJPG) or
        ``.mp4`` (mp4v). Video files are 8-bit whatever the bit depth. Written atomically.
    pixel_size_um, fps : float
        Camera calibration: um per pixel and frames per second.
    shape : (height, width)
        Frame shape in pixels.
    camera : Camera, optional
        Bit depth, noise, gain, exposure (default ``Camera()``: 16 bits, SNR 10, exposure
        half the frame interval).
    optics : Optics, optional
        Roller radius and blur, brightness spread, illumination, post contrast (default
        ``Optics()``: the reference experiment's rollers).
    seed : int or Generator, optional
        Source of the brightness factors and the noise.
    progress : bool
        Show a progress bar.
    **settings
        Single fields of :class:`Camera` or :class:`Optics` overriding ``camera`` and
        ``optics``, for short calls: ``render_movie(..., snr=4, bit_depth=8)``.

    Returns
    -------
    DataFrame
        The truth: a trajectory table in ``px`` and ``frame`` (``dt = 1``, ``pixel_size``
        and ``fps`` set) with the exposure-averaged centre of every roller whose centre is
        inside the field, one ``particle`` per contiguous stay in the field, plus
        ``source_particle`` (the label in ``table``) and ``brightness`` (its factor).
        ``attrs["params"]`` holds every setting of the camera and the optics.
    """
    camera, optics = split_settings(camera, optics, settings)
    validate_table(table)
    pixel_size_um = check_positive("pixel_size_um", pixel_size_um)
    fps = check_positive("fps", fps)
    height, width = _check_shape(shape)
    suffix = Path(path).suffix.lower()
    if suffix not in MOVIE_SUFFIXES:
        raise InputError(f"{os.fspath(path)}: movie must end in one of {list(MOVIE_SUFFIXES)}")
    rng = np.random.default_rng(seed)

    frames_px = _resample_to_frames(table, pixel_size_um, fps)
    n_frames = int(frames_px["frame"].max()) + 1 if len(frames_px) else 0
    if n_frames < 1:
        raise InputError("the trajectory table is empty: nothing to render")
    particles = np.unique(frames_px["particle"].to_numpy())
    factors = np.exp(optics.brightness_spread * rng.standard_normal(len(particles)))
    brightness = dict(zip(particles, factors, strict=True))
    gain = gain_for(camera, optics, max(brightness.values()))
    lighting = illumination(height, width, optics.illumination_gradient)
    static_e = _static_image(lattice, pixel_size_um, (height, width), camera, optics)
    radius_px = optics.roller_radius_um / pixel_size_um
    offsets = _subframe_offsets(camera.exposure, int(camera.n_subframes))
    by_frame = _rows_by_frame(frames_px, n_frames)
    truth_parts = []

    def frames() -> Iterator[np.ndarray]:
        for k in tqdm(range(n_frames), desc="render", disable=not progress, unit="frame"):
            rows = by_frame[k]
            xs, ys, amps, mean_x, mean_y = _subframe_spots(
                frames_px, rows, offsets, brightness, camera.peak_e
            )
            signal = np.zeros((height, width), np.float64)
            paint_discs(signal, xs, ys, amps, radius_px, optics.psf_sigma_px)
            expected = (static_e + signal) * lighting
            truth_parts.append(_truth_rows(frames_px, rows, k, mean_x, mean_y, brightness))
            yield expose(expected, camera, gain, rng)

    write_frames(frames(), path, n_frames, (height, width), camera.bit_depth, fps)
    truth = pd.concat(truth_parts, ignore_index=True) if truth_parts else pd.DataFrame()
    truth = _in_field_segments(truth, height, width)
    params = {
        "pixel_size_um": pixel_size_um,
        "fps": fps,
        "shape": [height, width],
        **dataclasses.asdict(camera),
        **dataclasses.asdict(optics),
        "n_subframes": int(camera.n_subframes),
        "gain_adu_per_e": gain,
        "seed": seed if isinstance(seed, int) else None,
        "n_frames": n_frames,
    }
    return make_table(
        truth,
        length_unit="px",
        time_unit="frame",
        dt=1.0,
        pixel_size=pixel_size_um,
        fps=fps,
        window=(-0.5, width - 0.5, -0.5, height - 0.5),
        source=os.fspath(path),
        params=params,
    )


def _check_shape(shape: tuple[int, int]) -> tuple[int, int]:
    try:
        height, width = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise InputError(f"shape must be (height, width), got {shape!r}") from None
    if height < 8 or width < 8:
        raise InputError(f"shape must be at least 8 x 8 pixels, got {shape!r}")
    return height, width


def _to_seconds_and_um(table: pd.DataFrame, pixel_size_um: float, fps: float):
    unit = table.attrs["length_unit"]
    if unit == "um":
        scale = 1.0 / pixel_size_um
    elif unit == "px":
        scale = 1.0
    else:
        raise InputError(f"render_movie needs a table in um or px, got length_unit {unit!r}")
    time_unit = table.attrs["time_unit"]
    times = frame_times(table)
    if time_unit == "frame":
        times = times / fps
    elif time_unit != "s":
        raise InputError(f"render_movie needs a table in s or frame, got time_unit {time_unit!r}")
    return scale, times


def _resample_to_frames(table: pd.DataFrame, pixel_size_um: float, fps: float) -> pd.DataFrame:
    """Positions in px at the movie's frame times (linear interpolation per particle)."""
    scale, times = _to_seconds_and_um(table, pixel_size_um, fps)
    frame_float = (times - times.min()) * fps
    x = table["x"].to_numpy() * scale
    y = table["y"].to_numpy() * scale
    on_grid = np.allclose(frame_float, np.round(frame_float), atol=1e-6)
    if on_grid:
        return pd.DataFrame(
            {
                "particle": table["particle"].to_numpy(),
                "frame": np.round(frame_float).astype(np.int64),
                "x": x,
                "y": y,
            }
        )
    parts = []
    particle = table["particle"].to_numpy()
    bounds = np.flatnonzero(np.diff(particle)) + 1
    for rows in np.split(np.arange(len(table)), bounds):
        f = frame_float[rows]
        k = np.arange(math.ceil(f[0] - 1e-9), math.floor(f[-1] + 1e-9) + 1)
        if len(k) == 0:
            continue
        parts.append(
            pd.DataFrame(
                {
                    "particle": particle[rows[0]],
                    "frame": k,
                    "x": np.interp(k, f, x[rows]),
                    "y": np.interp(k, f, y[rows]),
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


def _static_image(
    lattice: Lattice | None,
    pixel_size_um: float,
    shape: tuple[int, int],
    camera: Camera,
    optics: Optics,
) -> np.ndarray:
    """Background plus faint posts, in photo-electrons before illumination."""
    height, width = shape
    post_contrast = optics.post_contrast
    image = np.full((height, width), camera.background_e, np.float64)
    if lattice is None or lattice.n == 0 or post_contrast == 0:
        return image
    if lattice.length_unit == "um":
        scale = 1.0 / pixel_size_um
    elif lattice.length_unit == "px":
        scale = 1.0
    else:
        raise InputError(f"lattice must be in um or px to draw posts, got {lattice.length_unit!r}")
    radius = (lattice.b if lattice.b is not None else lattice.l) * scale
    centers = lattice.centers * scale
    inside = (
        (centers[:, 0] > -radius - 3)
        & (centers[:, 0] < width + radius + 3)
        & (centers[:, 1] > -radius - 3)
        & (centers[:, 1] < height + radius + 3)
    )
    posts = np.zeros_like(image)
    amps = np.full(int(inside.sum()), 1.0)
    paint_discs(posts, centers[inside, 0].copy(), centers[inside, 1].copy(), amps, radius, 1.0)
    # Overlapping posts do not add up: the lithographed material is one layer.
    image += post_contrast * camera.peak_e * np.minimum(posts, 1.0)
    return image


def _subframe_offsets(exposure: float, n_subframes: int) -> np.ndarray:
    """Times of the sub-frame samples relative to the frame time, in frames."""
    if n_subframes == 1 or exposure == 0:
        return np.zeros(1)
    return ((np.arange(n_subframes) + 0.5) / n_subframes - 0.5) * exposure


def _rows_by_frame(frames_px: pd.DataFrame, n_frames: int) -> list[np.ndarray]:
    frame = frames_px["frame"].to_numpy()
    order = np.argsort(frame, kind="stable")
    bounds = np.searchsorted(frame[order], np.arange(n_frames + 1))
    return [order[bounds[k] : bounds[k + 1]] for k in range(n_frames)]


def _subframe_spots(frames_px, rows, offsets, brightness, peak_e):
    """Sub-frame positions (linear interpolation to the neighbouring frames) and amplitudes."""
    x = frames_px["x"].to_numpy()
    y = frames_px["y"].to_numpy()
    particle = frames_px["particle"].to_numpy()
    frame = frames_px["frame"].to_numpy()
    n = len(frames_px)
    prev_ok = (
        (rows > 0)
        & (particle[np.maximum(rows - 1, 0)] == particle[rows])
        & (frame[np.maximum(rows - 1, 0)] == frame[rows] - 1)
    )
    next_ok = (
        (rows < n - 1)
        & (particle[np.minimum(rows + 1, n - 1)] == particle[rows])
        & (frame[np.minimum(rows + 1, n - 1)] == frame[rows] + 1)
    )
    prev = np.where(prev_ok, rows - 1, rows)
    nxt = np.where(next_ok, rows + 1, rows)
    # Velocity on each side of the frame time; one-sided where a neighbour is missing.
    vx_back = np.where(prev_ok, x[rows] - x[prev], x[nxt] - x[rows])
    vy_back = np.where(prev_ok, y[rows] - y[prev], y[nxt] - y[rows])
    vx_fwd = np.where(next_ok, x[nxt] - x[rows], vx_back)
    vy_fwd = np.where(next_ok, y[nxt] - y[rows], vy_back)
    s = offsets[None, :]
    vx = np.where(s < 0, vx_back[:, None], vx_fwd[:, None])
    vy = np.where(s < 0, vy_back[:, None], vy_fwd[:, None])
    xs = x[rows][:, None] + s * vx
    ys = y[rows][:, None] + s * vy
    factor = np.array([brightness[p] for p in particle[rows]])
    amps = np.repeat(factor * peak_e / len(offsets), len(offsets))
    return xs.ravel(), ys.ravel(), amps, xs.mean(axis=1), ys.mean(axis=1)


def _truth_rows(frames_px, rows, k, mean_x, mean_y, brightness) -> pd.DataFrame:
    particle = frames_px["particle"].to_numpy()[rows]
    return pd.DataFrame(
        {
            "source_particle": particle,
            "frame": np.full(len(rows), k, np.int64),
            "x": mean_x,
            "y": mean_y,
            "brightness": np.array([brightness[p] for p in particle]),
        }
    )


def _in_field_segments(truth: pd.DataFrame, height: int, width: int) -> pd.DataFrame:
    """Keep centres inside the field; one ``particle`` label per contiguous stay."""
    if truth.empty:
        return pd.DataFrame(
            {"particle": [], "frame": [], "x": [], "y": [], "source_particle": [], "brightness": []}
        )
    inside = (
        (truth["x"] >= -0.5)
        & (truth["x"] < width - 0.5)
        & (truth["y"] >= -0.5)
        & (truth["y"] < height - 0.5)
    )
    truth = truth.loc[inside].sort_values(["source_particle", "frame"]).reset_index(drop=True)
    new_stay = (truth["source_particle"].diff() != 0) | (truth["frame"].diff() != 1)
    truth.insert(0, "particle", np.cumsum(new_stay.to_numpy()) - 1)
    return truth


__all__ = [
    "BIGTIFF_BYTES",
    "MOVIE_SUFFIXES",
    "Camera",
    "Optics",
    "SimulatedMotion",
    "movie_lattice",
    "periodic_posts",
    "render_movie",
    "roller_motion",
    "simulated_motion",
]
