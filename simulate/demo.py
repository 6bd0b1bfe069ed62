"""Synthetic experiments: the model of the paper rendered into movies and post pictures.

Each movie is the model of the paper (eqs. 1-2: B l/v0 = 5 finite-range repulsion plus a
hard core of radius b with B_hc l/v0 = 100, and the rollers' own rotational diffusion D)
simulated by :func:`rollers.simulate.simulate_trajectories` in a periodic box that is
exactly the camera's field of view, rendered into a fluorescence movie by
:func:`rollers.simulate.movie.render_movie` and a picture of the posts by
:func:`rollers.simulate.post_image.render_post_image`. :func:`write_experiment` writes an
``experiment.toml`` naming the movies and the camera settings, and ``truth.json`` (the true
densities, speed, model parameters) beside them. The bundled demo (``data/demo``) is
``write_experiment(SyntheticSettings(), "data/demo")`` (``scripts/make_demo_experiment.py``).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from rollers.lattice import Lattice
from rollers.simulate.simulated_motion import SimulatedMotion

from rollers.core import atomic_output
from rollers.core import reference as ref
from rollers.core.jsonio import write_json


@dataclass(frozen=True)
class SyntheticSettings:
    """What a synthetic experiment is made of (defaults: the bundled demo).

    Lengths in um, times in s. ``densities`` are the reduced densities rho pi b^2.
    """

    densities: tuple[float, ...] = (0.2, 0.45, 0.9)
    size_px: int = 200
    n_frames: int = 300
    fps: float = 100.0
    pixel_size_um: float = ref.PIXEL_SIZE_UM
    n_rollers: int = 24
    v0_um_s: float = ref.SPEED_UM_S
    D_rot: float = ref.ROTATIONAL_DIFFUSIVITY_1_S
    post_radius_um: float = ref.POST_RADIUS_UM
    interaction_range_um: float = ref.INTERACTION_RANGE_UM
    roller_radius_um: float = ref.ROLLER_RADIUS_UM
    B: float = 5.0
    B_hc: float = 100.0
    snr: float = 12.0
    movie_suffix: str = ".avi"  # MJPG: the bundled demo stays a few MB
    seed: int = 2026

    @property
    def field_um(self) -> float:
        """Side of the field of view (= the periodic simulation box), um."""
        return self.size_px * self.pixel_size_um


def simulate_movie_tracks(
    settings: SyntheticSettings, rho_pi_b2: float, seed: int
) -> tuple[pd.DataFrame, Lattice]:
    """Simulate the model in a periodic box the size of the field; return (table, lattice).

    The table (um, s) has the positions folded back into the box, with a new particle
    label at each wrap (the camera sees a roller leave on one side and another enter on
    the other), exactly what a tracker can recover from the movie
    (:func:`rollers.simulate.simulated_motion.simulated_motion`).
    """
    motion = _simulated(settings, rho_pi_b2, seed, pixel_size_um=None)
    return motion.table, motion.lattice


def _simulated(
    settings: SyntheticSettings, rho_pi_b2: float, seed: int, pixel_size_um: float | None
) -> SimulatedMotion:
    """The demo's :func:`~rollers.simulate.simulated_motion.simulated_motion` at ``settings``."""
    from rollers.simulate.simulated_motion import simulated_motion

    motion = simulated_motion(
        settings.n_rollers,
        settings.n_frames,
        fps=settings.fps,
        field_um=settings.field_um,
        rho_pi_b2=rho_pi_b2,
        post_radius_um=settings.post_radius_um,
        interaction_range_um=settings.interaction_range_um,
        v0_um_s=settings.v0_um_s,
        D_rot=settings.D_rot,
        B=settings.B,
        B_hc=settings.B_hc,
        pixel_size_um=pixel_size_um,
        seed=seed,
    )
    motion.table.attrs["source"] = "make_demo_experiment"
    motion.table.attrs["params"] = asdict(settings)
    return motion


def render_acquisition(
    settings: SyntheticSettings, rho_pi_b2: float, folder: Path, name: str, seed: int
) -> dict[str, object]:
    """Simulate, render the movie and the post picture of one density; return its truth."""
    import cv2
    from rollers.simulate.movie import render_movie
    from rollers.simulate.post_image import render_post_image

    # Pixel (i, j) is centred on (j p, i p): the box is shifted by half a pixel so that it
    # coincides with the picture's window (-p/2, (W - 1/2) p).
    motion = _simulated(settings, rho_pi_b2, seed, pixel_size_um=settings.pixel_size_um)
    lattice, drawn, shifted = motion.lattice, motion.posts, motion.table
    shape = (settings.size_px, settings.size_px)
    movie = folder / f"{name}{settings.movie_suffix}"
    render_movie(
        shifted,
        drawn,
        movie,
        pixel_size_um=settings.pixel_size_um,
        fps=settings.fps,
        shape=shape,
        bit_depth=8,
        roller_radius_um=settings.roller_radius_um,
        snr=settings.snr,
        seed=seed + 1,
        progress=False,
    )
    picture = render_post_image(
        drawn, shape, settings.pixel_size_um, radius_um=settings.post_radius_um, seed=seed + 2
    )
    with atomic_output(folder / f"{name}_posts.png") as tmp:
        # An 8-bit camera: the background (1000 counts, +-15 % illumination) at about half
        # of full scale, so that nothing saturates.
        image = np.clip(picture.image / 8.0, 0, 255).astype(np.uint8)
        ok, png = cv2.imencode(".png", image)
        if not ok:
            raise RuntimeError(f"OpenCV could not encode {tmp.name} as PNG")
        tmp.write_bytes(png.tobytes())
    area = settings.field_um**2
    return {
        "name": name,
        "movie": movie.name,
        "posts": f"{name}_posts.png",
        "rho_pi_b2_nominal": rho_pi_b2,
        "rho_pi_b2": lattice.n * math.pi * settings.post_radius_um**2 / area,
        "n_posts": lattice.n,
        "v0_um_s": settings.v0_um_s,
        "D_rot_1_s": settings.D_rot,
        "B_l_over_v0": settings.B,
        "B_hc_l_over_v0": settings.B_hc,
        "seed": seed,
    }


def write_experiment(
    settings: SyntheticSettings, folder: str | os.PathLike[str], *, quiet: bool = False
) -> Path:
    """Render every density into ``folder`` with its ``experiment.toml``; return the TOML."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    truths = []
    for index, rho in enumerate(settings.densities):
        name = f"rho{rho:.2f}"
        if not quiet:
            print(f"rendering {name} ...", file=sys.stderr)
        truths.append(render_acquisition(settings, rho, folder, name, settings.seed + 10 * index))
    toml = [
        'name = "Synthetic demo experiment"',
        'description = "Quincke rollers among random posts, simulated with the model of the '
        'paper (B l/v0 = 5 plus hard core) and rendered by scripts/make_demo_experiment.py"',
        "",
        "[camera]",
        f'pixel_size = "{settings.pixel_size_um} um/px"',
        f'fps = "{settings.fps:g} Hz"',
        "",
        "[sample]",
        f'roller_radius = "{settings.roller_radius_um} um"',
        f'post_radius = "{settings.post_radius_um} um"',
        "",
        "[compare]",
        # The bundled study "hardcore" covers rho pi b^2 = 0.05-1.4 at l = 2 b.
        'source = "reference"',
    ]
    for truth in truths:
        toml += [
            "",
            "[[movie]]",
            f'name = "{truth["name"]}"',
            f'path = "{truth["movie"]}"',
            f'posts = "{truth["posts"]}"',
        ]
    path = folder / "experiment.toml"
    with atomic_output(path) as tmp:
        tmp.write_text("\n".join(toml) + "\n")
    write_json(folder / "truth.json", {"settings": asdict(settings), "movies": truths})
    return path
