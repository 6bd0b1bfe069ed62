"""Synthetic fluorescence movies of rollers among posts, with the truth beside them.

:func:`render_movie` turns a trajectory table (um, s) and a :class:`lattice.Lattice` into
the frames a fluorescence camera would record: each roller a blurred bright disc of radius
``a`` (per-roller brightness spread), motion blur over the exposure (sub-frame sampling),
a background with a linear illumination gradient, the posts as faint discs of radius ``b``,
Poisson shot noise plus Gaussian read noise at a chosen signal-to-noise ratio, and rollers
entering and leaving the field. Frames stream to a TIFF stack (BigTIFF when large) or to an
AVI/MP4 file one at a time, so memory does not grow with the movie length.

:func:`simulated_motion` drives the project simulator (paper eqs. 1-2) in physical units and
folds its periodic box into the field, for movies at the reference experiment's scale.
:func:`roller_motion` draws simple roller paths for test movies: constant speed ``v0``,
rotational diffusion ``D`` (the free-roller limit of paper eq. 1, ``dtheta = sqrt(2 D) xi``)
and specular reflection from the hard cores of the posts (radius ``b + a``), from each
other and from the walls of a box larger than the field. It is not the paper's model (no
finite-range torque); the simulator lives elsewhere in :mod:`simulate`.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import pandas as pd
from rollers.analysis.table import frame_times, make_table, validate_table
from rollers.lattice.core import Lattice
from tqdm.auto import tqdm

from rollers.core import InputError, atomic_output, check_positive

#: Above this many bytes of pixel data a TIFF stack is written as BigTIFF (classic TIFF
#: offsets are 32-bit and stop at 4 GiB; keep a safety margin for the page headers).
BIGTIFF_BYTES = 2**31
MOVIE_SUFFIXES = (".tif", ".tiff", ".avi", ".mp4")


@dataclass(frozen=True)
class _Camera:
    """Photon budget of the camera: background, roller peak, read noise, gain (ADU/e-)."""

    background_e: float
    peak_e: float
    read_noise_e: float
    gain_adu_per_e: float
    offset_adu: float
    full_scale: int


def render_movie(
    table: pd.DataFrame,
    lattice: Lattice | None,
    path: str | os.PathLike[str],
    *,
    pixel_size_um: float,
    fps: float,
    shape: tuple[int, int],
    bit_depth: int = 16,
    roller_radius_um: float = 2.4,
    psf_sigma_px: float = 0.6,
    brightness_spread: float = 0.15,
    exposure: float = 0.5,
    n_subframes: int = 5,
    snr: float = 10.0,
    background_e: float = 100.0,
    read_noise_e: float = 5.0,
    illumination_gradient: float = 0.2,
    post_contrast: float = 0.1,
    gain_adu_per_e: float | None = None,
    offset_adu: float = 10.0,
    seed: int | np.random.Generator | None = None,
    progress: bool = True,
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
        ``.mp4`` (mp4v). Video files are 8-bit whatever ``bit_depth``. Written atomically.
    pixel_size_um, fps : float
        Camera calibration: um per pixel and frames per second.
    shape : (height, width)
        Frame shape in pixels.
    bit_depth : {8, 12, 16}
        Camera bit depth; 8 writes ``uint8``, 12 and 16 write ``uint16``.
    roller_radius_um : float
        Roller radius ``a`` (2.4 um in the reference experiment, DESIGN.md section 2).
    psf_sigma_px : float
        Width of the edge blur (optics) of each disc, in pixels.
    brightness_spread : float
        Standard deviation of the log of the per-roller brightness factor (median 1).
    exposure : float
        Exposure as a fraction of the frame interval, in [0, 1]; 0 means no motion blur.
    n_subframes : int
        Sub-frame samples over the exposure (motion blur); 1 means no blur.
    snr : float
        Signal-to-noise ratio, defined as ``S / sqrt(B + sigma_r**2)`` where ``S`` is the
        peak photo-electron count above background of a roller of median brightness at
        rest, ``B`` the mean background photo-electrons per pixel (``background_e``) and
        ``sigma_r`` the read noise in electrons (``read_noise_e``): the denominator is
        the standard deviation of a background pixel.
    background_e, read_noise_e : float
        Mean background (e-/pixel) and Gaussian read noise (e- rms).
    illumination_gradient : float
        Relative change of illumination across the field (left to right and top to
        bottom, half each): the background and every signal are multiplied by it.
    post_contrast : float
        Post brightness above background as a fraction of ``S`` (negative: dark posts).
    gain_adu_per_e : float, optional
        Camera gain; by default 1 ADU/e-, reduced if needed so that the brightest
        expected pixel stays below 80% of full scale.
    offset_adu : float
        Camera bias added to every pixel.
    seed : int or Generator, optional
        Source of the brightness factors and the noise.
    progress : bool
        Show a progress bar.

    Returns
    -------
    DataFrame
        The truth: a trajectory table in ``px`` and ``frame`` (``dt = 1``, ``pixel_size``
        and ``fps`` set) with the exposure-averaged centre of every roller whose centre is
        inside the field, one ``particle`` per contiguous stay in the field, plus
        ``source_particle`` (the label in ``table``) and ``brightness`` (its factor).
    """
    validate_table(table)
    pixel_size_um = check_positive("pixel_size_um", pixel_size_um)
    fps = check_positive("fps", fps)
    height, width = _check_shape(shape)
    if bit_depth not in (8, 12, 16):
        raise InputError(f"bit_depth must be 8, 12 or 16, got {bit_depth!r}")
    if not 0.0 <= exposure <= 1.0:
        raise InputError(
            f"exposure must be a fraction of the frame interval in [0, 1], got {exposure}"
        )
    if int(n_subframes) < 1:
        raise InputError(f"n_subframes must be >= 1, got {n_subframes}")
    check_positive("snr", snr)
    check_positive("background_e", background_e)
    check_positive("read_noise_e", read_noise_e, allow_zero=True)
    suffix = Path(path).suffix.lower()
    if suffix not in MOVIE_SUFFIXES:
        raise InputError(f"{os.fspath(path)}: movie must end in one of {list(MOVIE_SUFFIXES)}")
    rng = np.random.default_rng(seed)

    frames_px = _resample_to_frames(table, pixel_size_um, fps)
    n_frames = int(frames_px["frame"].max()) + 1 if len(frames_px) else 0
    if n_frames < 1:
        raise InputError("the trajectory table is empty: nothing to render")
    particles = np.unique(frames_px["particle"].to_numpy())
    brightness = dict(
        zip(particles, np.exp(brightness_spread * rng.standard_normal(len(particles))), strict=True)
    )
    peak_e = snr * math.sqrt(background_e + read_noise_e**2)
    camera = _camera(
        bit_depth,
        background_e,
        peak_e,
        read_noise_e,
        gain_adu_per_e,
        offset_adu,
        illumination_gradient,
        post_contrast,
        max(brightness.values()),
    )
    illumination = _illumination(height, width, illumination_gradient)
    static_e = _static_image(lattice, pixel_size_um, height, width, camera, post_contrast)
    radius_px = roller_radius_um / pixel_size_um
    offsets = _subframe_offsets(exposure, int(n_subframes))
    by_frame = _rows_by_frame(frames_px, n_frames)
    truth_parts = []

    def frames() -> Iterator[np.ndarray]:
        for k in tqdm(range(n_frames), desc="render", disable=not progress, unit="frame"):
            rows = by_frame[k]
            xs, ys, amps, mean_x, mean_y = _subframe_spots(
                frames_px, rows, offsets, brightness, camera.peak_e
            )
            signal = np.zeros((height, width), np.float64)
            _paint_discs(signal, xs, ys, amps, radius_px, psf_sigma_px)
            expected = (static_e + signal) * illumination
            truth_parts.append(_truth_rows(frames_px, rows, k, mean_x, mean_y, brightness))
            yield _expose(expected, camera, rng, bit_depth)

    _write_frames(frames(), path, n_frames, (height, width), bit_depth, fps)
    truth = pd.concat(truth_parts, ignore_index=True) if truth_parts else pd.DataFrame()
    truth = _in_field_segments(truth, height, width)
    params = {
        "pixel_size_um": pixel_size_um,
        "fps": fps,
        "shape": [height, width],
        "bit_depth": bit_depth,
        "roller_radius_um": roller_radius_um,
        "psf_sigma_px": psf_sigma_px,
        "brightness_spread": brightness_spread,
        "exposure": exposure,
        "n_subframes": int(n_subframes),
        "snr": snr,
        "background_e": background_e,
        "read_noise_e": read_noise_e,
        "illumination_gradient": illumination_gradient,
        "post_contrast": post_contrast,
        "gain_adu_per_e": camera.gain_adu_per_e,
        "offset_adu": offset_adu,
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


def roller_motion(
    n_rollers: int,
    n_frames: int,
    *,
    fps: float = 188.0,
    field_um: tuple[float, float] = (300.0, 300.0),
    margin_um: float = 30.0,
    v0_um_s: float = 240.0,
    D_rot: float = 1.5,
    roller_radius_um: float = 2.4,
    exclusion_um: float = 12.0,
    lattice: Lattice | None = None,
    substeps: int = 4,
    seed: int | np.random.Generator | None = None,
) -> pd.DataFrame:
    """Simple roller paths for test movies: constant speed, rotational diffusion, reflections.

    Each roller moves at ``v0`` along its heading ``theta``; ``theta`` diffuses with
    ``D_rot`` (paper eq. 1 without obstacles: ``dtheta/dt = sqrt(2 D) xi``). A roller
    whose step would enter a post's hard core (radius ``b + a``), come closer than
    ``exclusion_um`` to another roller or leave the box reflects its heading specularly
    instead. The box is the field enlarged by ``margin_um`` on every side, so rollers
    enter and leave the field.

    Parameters
    ----------
    n_rollers, n_frames : int
        Number of rollers and of output frames.
    fps : float
        Output frames per second.
    field_um : (width, height)
        Field of view in um; the box is ``[-margin, W + margin] x [-margin, H + margin]``.
    margin_um : float
        Width of the band around the field where rollers also roll.
    v0_um_s, D_rot : float
        Speed (um/s) and rotational diffusivity (1/s).
    roller_radius_um : float
        Roller radius ``a``, added to the post radius for the hard core.
    exclusion_um : float
        Minimum centre-to-centre distance between rollers (0 for none).
    lattice : Lattice, optional
        Posts in um with the field's origin (e.g. from :func:`movie_lattice`).
    substeps : int
        Integration steps per frame.
    seed : int or Generator, optional
        Source of the initial positions, headings and noise.

    Returns
    -------
    DataFrame
        Trajectory table in ``um`` and ``s`` (``dt = 1 / fps``) with ``theta``.
    """
    fps = check_positive("fps", fps)
    if int(n_rollers) < 1 or int(n_frames) < 1:
        raise InputError(f"need n_rollers >= 1 and n_frames >= 1, got {n_rollers}, {n_frames}")
    rng = np.random.default_rng(seed)
    width_um, height_um = (float(v) for v in field_um)
    box = np.array([-margin_um, width_um + margin_um, -margin_um, height_um + margin_um])
    centers, core = _post_cores(lattice, roller_radius_um)
    start = _initial_positions(int(n_rollers), box, centers, core, exclusion_um, rng)
    heading = rng.uniform(-np.pi, np.pi, int(n_rollers))
    dt = 1.0 / (fps * int(substeps))
    kicks = rng.standard_normal((int(n_frames), int(substeps), int(n_rollers)))
    kicks *= math.sqrt(2.0 * D_rot * dt)
    xy, theta = _integrate_rollers(
        start, heading, kicks, v0_um_s * dt, box, centers, core, float(exclusion_um)
    )
    n = int(n_rollers)
    data = pd.DataFrame(
        {
            "particle": np.tile(np.arange(n), int(n_frames)),
            "frame": np.repeat(np.arange(int(n_frames)), n),
            "x": xy[:, :, 0].ravel(),
            "y": xy[:, :, 1].ravel(),
            "theta": theta.ravel(),
        }
    )
    params = {
        "n_rollers": n,
        "n_frames": int(n_frames),
        "fps": fps,
        "field_um": [width_um, height_um],
        "margin_um": margin_um,
        "v0_um_s": v0_um_s,
        "D_rot": D_rot,
        "roller_radius_um": roller_radius_um,
        "exclusion_um": exclusion_um,
        "substeps": int(substeps),
        "seed": seed if isinstance(seed, int) else None,
        "model": "constant speed + rotational diffusion + specular reflection",
    }
    return make_table(
        data,
        length_unit="um",
        time_unit="s",
        dt=1.0 / fps,
        fps=fps,
        window=(0.0, width_um, 0.0, height_um),
        source="roller_motion",
        params=params,
    )


@dataclass(frozen=True)
class SimulatedMotion:
    """Rollers of the paper's model in a periodic box folded into the camera's field.

    ``table`` is the trajectory table (um, s) of what the camera sees, ``lattice`` the
    periodic obstacle set that was simulated (box coordinates) and ``posts`` the posts to
    draw: ``lattice`` plus its periodic images near the box, in the table's coordinates.
    """

    table: pd.DataFrame
    lattice: Lattice
    posts: Lattice


def simulated_motion(
    n_rollers: int,
    n_frames: int,
    *,
    fps: float = 188.0,
    field_um: float = 368.0,
    rho_pi_b2: float = 0.45,
    post_radius_um: float = 10.0,
    interaction_range_um: float = 20.0,
    v0_um_s: float = 240.0,
    D_rot: float = 1.5,
    B: float = 5.0,
    B_hc: float = 100.0,
    pixel_size_um: float | None = None,
    seed: int = 0,
) -> SimulatedMotion:
    """Roller paths for synthetic movies from the project simulator, in physical units.

    The model of the paper (eqs. 1-2): constant speed ``v0``, finite-range repulsion
    ``B l/v0`` within ``l`` of each post plus the hard core ``B_hc l/v0`` within ``b``,
    and the rollers' own rotational diffusion ``D`` (DESIGN.md section 3), integrated by
    :func:`simulate.simulate_trajectories` among Poisson posts (``rho pi b^2``) in a
    periodic square box that is exactly the field of view. Positions are folded back into
    the box with a new particle label at each wrap: the camera sees a roller leave on one
    side and another enter on the other. Defaults are the reference experiment
    (DESIGN.md section 2: v0 = 240 um/s, D = 1.5 /s, b = 10 um, l = 2b, 188 fps) with the
    experiment's interaction strength ``B l/v0 = 5``; the roller radius ``a`` only enters
    the rendering (:func:`render_movie`).

    Parameters
    ----------
    n_rollers, n_frames : int
        Number of rollers and of output frames (at ``t = k / fps``).
    fps : float
        Frames per second.
    field_um : float
        Side of the square field (= periodic box), um; at least ``4 l``.
    rho_pi_b2 : float
        Reduced post density ``rho pi b^2``.
    post_radius_um, interaction_range_um : float
        Hard-core radius ``b`` and interaction range ``l`` (um).
    v0_um_s, D_rot : float
        Speed (um/s) and rotational diffusivity (1/s).
    B, B_hc : float
        Torque strengths ``B l/v0`` (range ``l``) and ``B_hc l/v0`` (range ``b``).
    pixel_size_um : float, optional
        When given, the box is moved by half a pixel, to ``[-p/2, side - p/2)``, so that
        it coincides with the camera's pixel window (pixel ``(i, j)`` centred on
        ``(j p, i p)``, see :func:`render_movie`); otherwise the box is ``[0, side)``.
    seed : int
        Source of the posts, the start states and the heading noise.

    Returns
    -------
    SimulatedMotion
        ``table`` (um, s, ``dt = 1 / fps``, ``window`` the box), ``lattice`` (periodic,
        unshifted) and ``posts`` (with periodic images within ``2 b`` of the box, shifted
        as the table).
    """
    from rollers.lattice.generate import poisson_lattice
    from rollers.simulate.run import initial_states, simulate_trajectories

    if int(n_rollers) < 1 or int(n_frames) < 1:
        raise InputError(f"need n_rollers >= 1 and n_frames >= 1, got {n_rollers}, {n_frames}")
    fps = check_positive("fps", fps)
    side = check_positive("field_um", field_um)
    v0_um_s = check_positive("v0_um_s", v0_um_s)
    interaction_range_um = check_positive("interaction_range_um", interaction_range_um)
    rng = np.random.default_rng(seed)
    lattice = poisson_lattice(
        box=side,
        l=interaction_range_um,
        b=post_radius_um,
        seed=rng,
        length_unit="um",
        rho_pi_b2=rho_pi_b2,
    )
    start_xy, start_theta = initial_states(lattice, int(n_rollers), "outside", rng)
    time_unit_s = interaction_range_um / v0_um_s  # l / v0
    times_s = np.arange(int(n_frames)) / fps
    traj = simulate_trajectories(
        lattice,
        start_xy,
        start_theta,
        times_s / time_unit_s,
        B=B,
        B_hc=B_hc,
        D=D_rot * time_unit_s,
        seed=int(rng.integers(2**31)),
    )
    params = {
        "n_rollers": int(n_rollers),
        "n_frames": int(n_frames),
        "fps": fps,
        "field_um": side,
        "rho_pi_b2": rho_pi_b2,
        "post_radius_um": post_radius_um,
        "interaction_range_um": interaction_range_um,
        "v0_um_s": v0_um_s,
        "D_rot": D_rot,
        "B": B,
        "B_hc": B_hc,
        "pixel_size_um": pixel_size_um,
        "seed": seed,
        "model": "paper eqs. 1-2 (simulate.simulate_trajectories), periodic box folded",
    }
    table = _folded_table(traj.x, traj.y, times_s, side, fps, params)
    posts = periodic_posts(lattice, margin_um=2 * post_radius_um)
    if pixel_size_um is not None:
        half = 0.5 * check_positive("pixel_size_um", pixel_size_um)
        shifted = table.copy()
        shifted[["x", "y"]] -= half
        shifted.attrs = {**table.attrs, "window": (-half, side - half, -half, side - half)}
        table = shifted
        posts = Lattice(
            centers=posts.centers - half,
            l=posts.l,
            b=posts.b,
            window=posts.window,
            length_unit="um",
        )
    return SimulatedMotion(table=table, lattice=lattice, posts=posts)


def periodic_posts(lattice: Lattice, margin_um: float) -> Lattice:
    """The posts of a periodic lattice plus their images within ``margin_um`` of the box
    (for drawing: a post across the edge of the field shows on both sides)."""
    side_x, side_y = lattice.box  # type: ignore[misc]
    shifted = [
        lattice.centers + np.array([dx * side_x, dy * side_y])
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
    ]
    centers = np.concatenate(shifted)
    keep = (
        (centers[:, 0] > -margin_um)
        & (centers[:, 0] < side_x + margin_um)
        & (centers[:, 1] > -margin_um)
        & (centers[:, 1] < side_y + margin_um)
    )
    return Lattice(
        centers=centers[keep],
        l=lattice.l,
        b=lattice.b,
        window=(-margin_um, side_x + margin_um, -margin_um, side_y + margin_um),
        length_unit="um",
    )


def _folded_table(
    x: np.ndarray, y: np.ndarray, times_s: np.ndarray, side: float, fps: float, params: dict
) -> pd.DataFrame:
    """Unwrapped paths folded into ``[0, side)``, a new particle label at every wrap."""
    n_p, n_t = x.shape
    wraps_x = np.floor(x / side)
    wraps_y = np.floor(y / side)
    changed = np.zeros_like(x, dtype=bool)
    changed[:, 1:] = (np.diff(wraps_x, axis=1) != 0) | (np.diff(wraps_y, axis=1) != 0)
    segment = np.cumsum(changed, axis=1) + (np.arange(n_p) * n_t)[:, None]
    data = pd.DataFrame(
        {
            "particle": segment.ravel(),
            "frame": np.tile(np.arange(n_t), n_p),
            "x": (x - wraps_x * side).ravel(),
            "y": (y - wraps_y * side).ravel(),
            "t": np.tile(times_s, n_p),
        }
    )
    data["particle"] = pd.factorize(data["particle"])[0]
    return make_table(
        data,
        length_unit="um",
        time_unit="s",
        dt=1.0 / fps,
        fps=fps,
        window=(0.0, side, 0.0, side),
        source="simulated_motion",
        params=params,
    )


def movie_lattice(
    field_um: tuple[float, float],
    *,
    rho_pi_b2: float = 0.45,
    b_um: float = 10.0,
    margin_um: float = 30.0,
    seed: int | np.random.Generator | None = None,
) -> Lattice:
    """Poisson posts of radius ``b_um`` over the field plus a margin, in um, field origin.

    Uses :func:`lattice.generate.poisson_lattice` (uniform, overlapping posts) in a box
    enlarged by ``margin_um`` and shifts it so that the field is ``[0, W] x [0, H]``.
    """
    from rollers.lattice.generate import poisson_lattice

    width_um, height_um = (float(v) for v in field_um)
    box = (width_um + 2 * margin_um, height_um + 2 * margin_um)
    drawn = poisson_lattice(
        box=box, l=2 * b_um, b=b_um, seed=seed, length_unit="um", rho_pi_b2=rho_pi_b2
    )
    return Lattice(
        centers=drawn.centers - margin_um,
        l=drawn.l,
        b=drawn.b,
        window=(-margin_um, width_um + margin_um, -margin_um, height_um + margin_um),
        length_unit="um",
        meta={**drawn.meta, "shifted_by_um": -margin_um},
    )


# --------------------------------------------------------------------------- rendering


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


def _camera(
    bit_depth,
    background_e,
    peak_e,
    read_noise_e,
    gain,
    offset_adu,
    gradient,
    post_contrast,
    max_brightness,
) -> _Camera:
    full_scale = 2**bit_depth - 1
    brightest_e = (background_e + peak_e * (max_brightness + max(post_contrast, 0.0))) * (
        1 + abs(gradient) / 2
    )
    brightest_e += 5 * math.sqrt(brightest_e + read_noise_e**2)
    if gain is None:
        gain = min(1.0, 0.8 * (full_scale - offset_adu) / brightest_e)
    check_positive("gain_adu_per_e", gain)
    return _Camera(background_e, peak_e, read_noise_e, float(gain), float(offset_adu), full_scale)


def _illumination(height: int, width: int, gradient: float) -> np.ndarray:
    """Relative illumination: a linear ramp, ``1 +- gradient/2`` from corner to corner."""
    ramp_x = (np.arange(width) / max(width - 1, 1) - 0.5) * gradient / 2
    ramp_y = (np.arange(height) / max(height - 1, 1) - 0.5) * gradient / 2
    return (1.0 + ramp_y[:, None] + ramp_x[None, :]).astype(np.float64)


def _static_image(lattice, pixel_size_um, height, width, camera, post_contrast) -> np.ndarray:
    """Background plus faint posts, in photo-electrons before illumination."""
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
    _paint_discs(posts, centers[inside, 0].copy(), centers[inside, 1].copy(), amps, radius, 1.0)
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


@numba.njit(cache=True)
def _paint_discs(image, xs, ys, amps, radius, edge_sigma):  # pragma: no cover - numba
    """Add blurred discs ``amp * erfc((r - radius) / (sqrt(2) sigma)) / 2`` in place.

    Hand-written because only a small patch around each disc is touched: a full-frame
    Gaussian per roller would cost a frame's worth of work per roller.
    """
    height, width = image.shape
    half = radius + 4.0 * edge_sigma + 1.0
    scale = 1.0 / (math.sqrt(2.0) * edge_sigma)
    for n in range(xs.shape[0]):
        x0 = xs[n]
        y0 = ys[n]
        j0 = max(0, int(x0 - half))
        j1 = min(width - 1, int(x0 + half) + 1)
        i0 = max(0, int(y0 - half))
        i1 = min(height - 1, int(y0 + half) + 1)
        for i in range(i0, i1 + 1):
            dy = i - y0
            for j in range(j0, j1 + 1):
                dx = j - x0
                r = math.sqrt(dx * dx + dy * dy)
                image[i, j] += amps[n] * 0.5 * math.erfc((r - radius) * scale)


def _expose(expected_e, camera: _Camera, rng, bit_depth: int) -> np.ndarray:
    """Shot noise (Poisson), read noise (Gaussian), gain, bias, quantisation and clipping."""
    electrons = rng.poisson(expected_e).astype(np.float64)
    if camera.read_noise_e > 0:
        electrons += rng.normal(0.0, camera.read_noise_e, electrons.shape)
    adu = np.rint(electrons * camera.gain_adu_per_e + camera.offset_adu)
    np.clip(adu, 0, camera.full_scale, out=adu)
    return adu.astype(np.uint8 if bit_depth == 8 else np.uint16)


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


def _write_frames(frames, path, n_frames, shape, bit_depth, fps) -> None:
    suffix = Path(path).suffix.lower()
    with atomic_output(path) as tmp:
        if suffix in (".tif", ".tiff"):
            import tifffile

            itemsize = 1 if bit_depth == 8 else 2
            bigtiff = n_frames * shape[0] * shape[1] * itemsize > BIGTIFF_BYTES
            with tifffile.TiffWriter(tmp, bigtiff=bigtiff) as writer:
                for frame in frames:
                    writer.write(frame, contiguous=True, photometric="minisblack")
        else:
            _write_video(frames, tmp, suffix, shape, bit_depth, fps)


def _write_video(frames, tmp: Path, suffix: str, shape, bit_depth: int, fps: float) -> None:
    import cv2

    if bit_depth != 8:
        warnings.warn(
            f"{suffix} videos are 8-bit: frames are scaled down from {bit_depth} bits", stacklevel=3
        )
    fourcc = cv2.VideoWriter_fourcc(*("MJPG" if suffix == ".avi" else "mp4v"))
    writer = cv2.VideoWriter(str(tmp), fourcc, float(fps), (shape[1], shape[0]), isColor=False)
    if not writer.isOpened():
        raise InputError(f"{tmp}: OpenCV cannot write {suffix} videos here")
    shift = bit_depth - 8
    try:
        for frame in frames:
            writer.write((frame >> shift).astype(np.uint8) if shift else frame)
    finally:
        writer.release()


# --------------------------------------------------------------------------- motion


def _post_cores(lattice: Lattice | None, roller_radius_um: float):
    if lattice is None or lattice.n == 0:
        return np.zeros((0, 2)), 0.0
    if lattice.length_unit != "um":
        raise InputError(f"roller_motion needs a lattice in um, got {lattice.length_unit!r}")
    radius = lattice.b if lattice.b is not None else lattice.l
    return np.ascontiguousarray(lattice.centers), float(radius + roller_radius_um)


def _initial_positions(n, box, centers, core, exclusion, rng) -> np.ndarray:
    """Uniform positions outside the post cores and apart from each other (rejection)."""
    positions = np.empty((n, 2))
    placed = 0
    for _ in range(1000 * n):
        trial = np.array([rng.uniform(box[0], box[1]), rng.uniform(box[2], box[3])])
        if len(centers) and (np.hypot(*(centers - trial).T) < core).any():
            continue
        if placed and (np.hypot(*(positions[:placed] - trial).T) < exclusion).any():
            continue
        positions[placed] = trial
        placed += 1
        if placed == n:
            return positions
    raise InputError(f"cannot place {n} rollers in the free space of the box; use fewer")


@numba.njit(cache=True)
def _reflect(vx, vy, dx, dy, reach2):  # pragma: no cover - numba
    """Heading after a specular bounce off a disc whose centre is at -(dx, dy), if within."""
    if dx * dx + dy * dy >= reach2:
        return vx, vy
    norm = math.sqrt(dx * dx + dy * dy) + 1e-12
    ux = dx / norm
    uy = dy / norm
    dot = vx * ux + vy * uy
    if dot < 0:
        vx -= 2 * dot * ux
        vy -= 2 * dot * uy
    return vx, vy


@numba.njit(cache=True)
def _integrate_rollers(
    start, heading, kicks, step, box, centers, core, exclusion
):  # pragma: no cover
    """Euler steps of constant speed with heading noise and specular reflections."""
    n_frames, substeps, n = kicks.shape
    xy = np.empty((n_frames, n, 2))
    theta_out = np.empty((n_frames, n))
    pos = start.copy()
    theta = heading.copy()
    core2 = core * core
    excl2 = exclusion * exclusion
    for k in range(n_frames):
        xy[k] = pos
        theta_out[k] = theta
        for s in range(substeps):
            for i in range(n):
                theta[i] += kicks[k, s, i]
                vx = math.cos(theta[i])
                vy = math.sin(theta[i])
                nx = pos[i, 0] + step * vx
                ny = pos[i, 1] + step * vy
                # Walls of the box: reflect the heading component normal to the wall.
                if nx < box[0] or nx > box[1]:
                    vx = -vx
                if ny < box[2] or ny > box[3]:
                    vy = -vy
                for c in range(centers.shape[0]):
                    vx, vy = _reflect(vx, vy, nx - centers[c, 0], ny - centers[c, 1], core2)
                for j in range(n):
                    if j != i:
                        vx, vy = _reflect(vx, vy, nx - pos[j, 0], ny - pos[j, 1], excl2)
                theta[i] = math.atan2(vy, vx)
                nx = pos[i, 0] + step * vx
                ny = pos[i, 1] + step * vy
                if _free(nx, ny, i, pos, box, centers, core2, excl2):
                    pos[i, 0] = nx
                    pos[i, 1] = ny
    return xy, theta_out


@numba.njit(cache=True)
def _free(x, y, i, pos, box, centers, core2, excl2):  # pragma: no cover - numba
    if x < box[0] or x > box[1] or y < box[2] or y > box[3]:
        return False
    for c in range(centers.shape[0]):
        dx = x - centers[c, 0]
        dy = y - centers[c, 1]
        if dx * dx + dy * dy < core2:
            return False
    for j in range(pos.shape[0]):
        if j != i:
            dx = x - pos[j, 0]
            dy = y - pos[j, 1]
            if dx * dx + dy * dy < excl2:
                return False
    return True


__all__ = [
    "BIGTIFF_BYTES",
    "SimulatedMotion",
    "movie_lattice",
    "periodic_posts",
    "render_movie",
    "roller_motion",
    "simulated_motion",
]
