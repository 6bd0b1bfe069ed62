"""Defaults that hold off the reference experiment (issue 15 item 4), on movies drawn by the
independent renderer of ``tests/_beads.py``: Brownian beads (Airy spots, dark on bright,
with drift, trackpy's walkthrough kind) and crowded rollers that touch."""

from __future__ import annotations

import numpy as np
import pytest
import trackpy as tp
from _beads import brownian_tracks, crowded_rollers, recall, render
from rollers.tracking import track_movie
from rollers.tracking.defaults import (
    feature_sigma,
    measured_diameter,
    measured_step,
    robust_minmass,
)

from rollers import analysis
from rollers.core import InputError

PIXEL_UM = 0.35  # trackpy's walkthrough: 0.35 um/px, 24 fps, 1 um beads
FPS = 24.0
D_PX2 = 0.4 / (PIXEL_UM**2 * FPS)  # D = 0.4 um^2/s, in px^2 per frame


@pytest.fixture(scope="module")
def beads():
    shape = (256, 256)
    truth = brownian_tracks(40, 60, shape, diffusion_px2=D_PX2, drift_px=(0.06, 0.02), seed=11)
    frames = render(truth, shape, spot="airy", size_px=4.0, photons=15.0, seed=12)
    return truth, frames


def test_brownian_beads_at_the_defaults(beads):
    """The roller defaults gave diameter 17 px and a search range of 86 px here (too many
    candidate links); measured in the movie, they track the beads."""
    truth, frames = beads
    tracks = track_movie(frames, PIXEL_UM, FPS, invert=True, processes=1, progress=False)
    params = tracks.attrs["params"]
    assert params["detection"]["diameter"] in (7, 9)
    assert 2 < params["linking"]["search_range_px"] < 8
    assert params["linking"]["search_range_from"] == "measured"
    assert params["linking"]["v0_um_s"] is None  # no roller speed claimed for beads
    inner = truth[truth["x"].between(8, 248) & truth["y"].between(8, 248)]
    assert recall(tracks, inner, 1.0) > 0.97
    lengths = tracks.groupby("particle").size()
    assert lengths.median() >= 50  # 60 frames: the tracks hold together
    # The diffusivity, drift removed, from trackpy's own emsd on our table.
    moved = analysis.subtract_drift(tracks)
    emsd = tp.emsd(moved, mpp=PIXEL_UM, fps=FPS, max_lagtime=10)
    slope = np.polyfit(emsd.index, emsd.to_numpy(), 1)[0]
    assert slope / 4 == pytest.approx(0.4, rel=0.15)


def test_crowded_rollers_recall_at_defaults_matches_diameter_5():
    """60 rollers (4.8 um at 1.15 um/px), 15 pairs rolling side by side at 0.5-4 px gaps:
    trackpy's separation (diameter + 1) dropped the dimmer of close pairs."""
    shape = (512, 512)
    truth = crowded_rollers(
        30, 15, 12, shape, diameter_px=4.8 / 1.15, step_px=1.1, gap_px=(0.5, 4.0), seed=1
    )
    frames = render(
        truth, shape, spot="disc", size_px=2.4 / 1.15, blur_px=0.8, background=15.0,
        contrast=140.0, photons=3.0, seed=2,
    )  # fmt: skip
    inner = truth[truth["x"].between(8, 504) & truth["y"].between(8, 504)]
    common = {"processes": 1, "progress": False, "search_range_px": 4.0}
    defaults = track_movie(frames, 1.15, 188.0, roller_diameter_um=4.8, **common)
    five = track_movie(frames, 1.15, 188.0, diameter=5, **common)
    seven = track_movie(frames, 1.15, 188.0, diameter=7, **common)  # trackpy's separation 8
    scores = {
        name: recall(t, inner, 1.5)
        for name, t in [("defaults", defaults), ("5", five), ("7", seven)]
    }
    print(scores)
    assert defaults.attrs["params"]["detection"]["diameter"] == 7
    assert scores["defaults"] >= scores["5"] - 0.005
    assert scores["defaults"] > 0.98 and scores["7"] < scores["defaults"] - 0.1


def test_measured_sizes_and_minmass_on_three_spot_models(beads):
    _, frames = beads
    assert measured_diameter(feature_sigma(list(frames[:3]), invert=True)) in (7, 9)
    truth = crowded_rollers(25, 0, 3, (256, 256), diameter_px=4.17, step_px=1.0, seed=3)
    discs = render(truth, (256, 256), spot="disc", size_px=2.08, background=15.0,
                   contrast=140.0, photons=3.0, seed=4)  # fmt: skip
    assert measured_diameter(feature_sigma(list(discs))) == 7
    assert measured_diameter(1.0) == 5 and measured_diameter(0.5) == 3
    # minmass: many features and few noise maxima must not push the cut above them all.
    rng = np.random.default_rng(0)
    mass = np.concatenate([rng.normal(60, 10, 150), rng.normal(700, 100, 40)])
    cut, _ = robust_minmass(mass)
    assert 100 < cut < 500
    with pytest.raises(InputError, match="--minmass"):
        robust_minmass(rng.normal(60, 10, 20_000) + np.r_[np.zeros(19_999), 5.0])


def test_ambiguous_displacements_ask_for_the_search_range():
    rng = np.random.default_rng(1)
    import pandas as pd

    grid = np.stack(np.meshgrid(np.arange(10) * 5.0, np.arange(10) * 5.0), -1).reshape(-1, 2)
    a = pd.DataFrame({"frame": 0, "x": grid[:, 0], "y": grid[:, 1]})
    b = a.assign(frame=1, x=a["x"] + rng.uniform(3.0, 4.0, len(a)))  # > half the spacing
    with pytest.raises(InputError, match="--search-range"):
        measured_step(pd.concat([a, b]))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, "no spot stands out.*--diameter"),
        ({"diameter": 7}, "no features found.*--minmass"),
    ],
)
def test_all_black_movie_is_an_error(kwargs, message):
    black = np.zeros((6, 64, 64), np.uint8)
    with pytest.raises(InputError, match=message):
        track_movie(black, 1.15, 100.0, processes=1, progress=False, **kwargs)


def test_pixel_size_in_nm_is_caught_before_the_work(beads):
    _, frames = beads
    with pytest.raises(InputError, match="in nm"):
        track_movie(frames, 350.0, FPS, invert=True, processes=1)
    # 3.5 um/px (10x too large) passes that bound; the 1 um beads it implies would be
    # 0.3 px, not the 4 px spots seen.
    with pytest.raises(InputError, match="check --pixel-size"):
        track_movie(frames, 3.5, FPS, roller_diameter_um=1.0, invert=True, processes=1)
    with pytest.raises(InputError, match="percentile"):
        track_movie(frames, PIXEL_UM, FPS, percentile=150, processes=1)
