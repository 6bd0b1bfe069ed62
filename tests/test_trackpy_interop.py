"""Our tables read right in trackpy, and trackpy's read right in ours (issue 15 items 1-2).

``rollers track`` writes trackpy's convention (x, y in px, ``frame``; the calibration in
the metadata): trackpy's own functions on it give the numbers of :mod:`analysis` in um
and s. The movie is drawn by the independent renderer of ``tests/_beads.py`` (Brownian
beads, Airy spots, dark on bright, with drift), not by the project's roller renderer.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import trackpy as tp
from _beads import brownian_tracks, render
from rollers.tracking import track_movie

from rollers import analysis

PIXEL_UM = 0.35
FPS = 24.0
SHAPE = (192, 192)


@pytest.fixture(scope="module")
def bead_tracks():
    truth = brownian_tracks(30, 80, SHAPE, diffusion_px2=0.12, drift_px=(0.06, -0.04), seed=3)
    frames = render(truth, SHAPE, spot="airy", size_px=4.0, seed=4)
    tracks = track_movie(
        frames,
        PIXEL_UM,
        FPS,
        diameter=11,
        minmass=150,
        invert=True,
        search_range_px=4.0,
        processes=1,
        progress=False,
    )
    assert tracks["particle"].nunique() >= 25
    return tracks


def test_table_is_in_trackpys_convention(bead_tracks):
    assert bead_tracks.attrs["length_unit"] == "px" and bead_tracks.attrs["time_unit"] == "frame"
    assert bead_tracks.attrs["pixel_size"] == PIXEL_UM and bead_tracks.attrs["fps"] == FPS
    assert {"particle", "frame", "x", "y", "mass"} <= set(bead_tracks.columns)
    # Overlays the movie's pixels without conversion: inside the frame.
    assert bead_tracks["x"].between(-0.5, SHAPE[1] - 0.5).all()


def test_emsd_and_imsd_equal_ours(bead_tracks):
    theirs = tp.emsd(bead_tracks, mpp=PIXEL_UM, fps=FPS, max_lagtime=30)
    # trackpy's estimator (trajectories weighted by independent measurements) exactly:
    ours = analysis.emsd(bead_tracks, max_lag_frames=30)
    np.testing.assert_allclose(ours["msd"].to_numpy(), theirs.to_numpy(), rtol=1e-9)
    np.testing.assert_allclose(ours["t"].to_numpy(), theirs.index.to_numpy(), rtol=1e-12)
    assert ours.attrs["length_unit"] == "um" and ours.attrs["time_unit"] == "s"
    # ... and the pair-weighted MSD of rollers analyze: the same quantity, another weighting.
    pooled = analysis.msd(bead_tracks, max_lag_frames=30)["msd"].to_numpy()[1:]
    np.testing.assert_allclose(pooled, theirs.to_numpy(), rtol=0.05)
    # Per particle: trackpy.imsd against msd_per_particle, every trajectory.
    per = analysis.msd_per_particle(bead_tracks, 10)
    imsd = tp.imsd(bead_tracks, mpp=PIXEL_UM, fps=FPS, max_lagtime=10)
    rows = [list(per.particle).index(p) for p in imsd.columns]
    np.testing.assert_allclose(per.value[rows, 1:11].T, imsd.to_numpy(), rtol=1e-9)


def test_filter_stubs_output_is_a_table(bead_tracks):
    stubs = tp.filter_stubs(bead_tracks, 20)  # index: frame, unsorted by particle
    table = analysis.from_trackpy(stubs, pixel_size=PIXEL_UM, fps=FPS)
    assert table["particle"].nunique() == stubs["particle"].nunique()
    ours = analysis.emsd(table, max_lag_frames=5)["msd"].to_numpy()
    theirs = tp.emsd(stubs, mpp=PIXEL_UM, fps=FPS, max_lagtime=5).to_numpy()
    np.testing.assert_allclose(ours, theirs, rtol=1e-9)


def test_subtract_drift_output_is_a_table(bead_tracks):
    drift = tp.compute_drift(bead_tracks)
    moved = tp.subtract_drift(bead_tracks.copy(), drift)  # 'particle' index level AND column
    assert "frame" in moved.index.names or moved.index.name == "frame"
    table = analysis.from_trackpy(moved.sample(frac=1.0, random_state=0), pixel_size=PIXEL_UM)
    assert table.attrs["length_unit"] == "px" and table.attrs["time_unit"] == "frame"
    assert isinstance(table.index, pd.RangeIndex) and len(table) == len(bead_tracks)


def test_compute_and_subtract_drift_equal_trackpys(bead_tracks):
    ours = analysis.compute_drift(bead_tracks)  # um, like every statistic
    theirs = tp.compute_drift(bead_tracks)  # px
    np.testing.assert_array_equal(ours.index.to_numpy(), theirs.index.to_numpy())
    np.testing.assert_allclose(ours["x"].to_numpy(), theirs["x"].to_numpy() * PIXEL_UM)
    np.testing.assert_allclose(ours["y"].to_numpy(), theirs["y"].to_numpy() * PIXEL_UM)
    # The truth drifts by (0.06, -0.04) px per frame.
    slope = np.polyfit(ours.index.to_numpy(), ours["x"].to_numpy() / PIXEL_UM, 1)[0]
    assert slope == pytest.approx(0.06, abs=0.02)
    moved = analysis.subtract_drift(bead_tracks)
    assert moved.attrs["length_unit"] == "px"
    reference = tp.subtract_drift(bead_tracks.copy(), theirs).reset_index(drop=True)
    reference = reference.sort_values(["particle", "frame"], ignore_index=True)
    np.testing.assert_allclose(moved["x"].to_numpy(), reference["x"].to_numpy(), atol=1e-9)
    np.testing.assert_allclose(moved["y"].to_numpy(), reference["y"].to_numpy(), atol=1e-9)
