"""Rollers of the paper's model for synthetic movies, in physical units.

:func:`simulated_motion` drives the project simulator (paper eqs. 1-2,
:func:`rollers.simulate.simulate_trajectories`) in physical units in a periodic box that
is exactly the camera's field, and folds the box into the field: a roller leaving on one
side is another one entering on the other. :func:`periodic_posts` adds the posts' periodic
images near the box, for drawing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from rollers.analysis.table import make_table
from rollers.lattice.core import Lattice

from rollers.core import InputError, check_positive
from rollers.core.reference import (
    FPS,
    INTERACTION_RANGE_UM,
    POST_RADIUS_UM,
    ROTATIONAL_DIFFUSIVITY_1_S,
    SPEED_UM_S,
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
    fps: float = FPS,
    field_um: float = 368.0,
    rho_pi_b2: float = 0.45,
    post_radius_um: float = POST_RADIUS_UM,
    interaction_range_um: float = INTERACTION_RANGE_UM,
    v0_um_s: float = SPEED_UM_S,
    D_rot: float = ROTATIONAL_DIFFUSIVITY_1_S,
    B: float = 5.0,
    B_hc: float = 100.0,
    pixel_size_um: float | None = None,
    seed: int = 0,
) -> SimulatedMotion:
    """Roller paths for synthetic movies from the project simulator, in physical units.

    The model of the paper (eqs. 1-2): constant speed ``v0``, finite-range repulsion
    ``B l/v0`` within ``l`` of each post plus the hard core ``B_hc l/v0`` within ``b``,
    and the rollers' own rotational diffusion ``D`` (docs/design.md section 3), integrated by
    :func:`simulate.simulate_trajectories` among Poisson posts (``rho pi b^2``) in a
    periodic square box that is exactly the field of view. Positions are folded back into
    the box with a new particle label at each wrap: the camera sees a roller leave on one
    side and another enter on the other. Defaults are the reference experiment
    (docs/design.md section 2: v0 = 240 um/s, D = 1.5 /s, b = 10 um, l = 2b, 188 fps) with the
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


__all__ = ["SimulatedMotion", "periodic_posts", "simulated_motion"]
