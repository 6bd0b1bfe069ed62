"""The synthetic movies' own simple rollers: constant speed, rotational diffusion, reflections.

:func:`roller_motion` draws roller paths for test movies: constant speed ``v0``,
rotational diffusion ``D`` (the free-roller limit of paper eq. 1, ``dtheta = sqrt(2 D)
xi``) and specular reflection from the hard cores of the posts (radius ``b + a``), from
each other and from the walls of a box larger than the field. It is not the paper's model
(no finite-range torque; that is :mod:`rollers.simulate.simulated_motion`).
:func:`movie_lattice` draws Poisson posts over a field and its margin.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pandas as pd
from rollers.analysis.table import make_table
from rollers.lattice.core import Lattice

from rollers.core import InputError, check_positive
from rollers.core.reference import (
    FPS,
    POST_RADIUS_UM,
    ROLLER_RADIUS_UM,
    ROTATIONAL_DIFFUSIVITY_1_S,
    SPEED_UM_S,
)


def roller_motion(
    n_rollers: int,
    n_frames: int,
    *,
    fps: float = FPS,
    field_um: tuple[float, float] = (300.0, 300.0),
    margin_um: float = 30.0,
    v0_um_s: float = SPEED_UM_S,
    D_rot: float = ROTATIONAL_DIFFUSIVITY_1_S,
    roller_radius_um: float = ROLLER_RADIUS_UM,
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


def movie_lattice(
    field_um: tuple[float, float],
    *,
    rho_pi_b2: float = 0.45,
    b_um: float = POST_RADIUS_UM,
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


__all__ = ["movie_lattice", "roller_motion"]
