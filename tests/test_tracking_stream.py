"""Streaming linking (features on disk, linked frame by frame) equals the in-memory path.

:func:`tracking.track_movie` writes the features chunk by chunk to a Parquet file and links
them back frame by frame (:func:`tracking.link.link_feature_file`), so peak memory does not
grow with the movie length (issue 4, "Speed and memory"). These tests check that the table
is the one :func:`tracking.link_features` gives on the same features in memory: particle
labels, frames, times and positions exactly, the float32 columns to float32 rounding.
"""

import numpy as np
import pandas as pd
import pytest
from rollers.simulate.movie import movie_lattice, render_movie, roller_motion
from rollers.tracking import auto_minmass, link_features, locate_frames, open_movie, track_movie
from rollers.tracking.detect import COLUMNS
from rollers.tracking.link import FEATURE_DTYPES, FeatureFile, link_feature_file

from rollers.core import InputError

PIXEL_UM = 1.15
FPS = 188.0
EXACT = ["particle", "frame", "x", "y"]
COMPACT = [c for c, d in FEATURE_DTYPES.items() if d == np.float32]


def _assert_same_table(streamed: pd.DataFrame, reference: pd.DataFrame) -> None:
    assert list(streamed.columns) == list(reference.columns)
    assert len(streamed) == len(reference)
    for column in EXACT:
        np.testing.assert_array_equal(streamed[column].to_numpy(), reference[column].to_numpy())
    for column in COMPACT:
        assert streamed[column].dtype == np.float32
        np.testing.assert_array_equal(
            streamed[column].to_numpy(), reference[column].to_numpy().astype(np.float32)
        )
    for key in ("dt", "pixel_size", "fps", "window", "source"):
        assert streamed.attrs[key] == reference.attrs[key]
    linking = dict(streamed.attrs["params"]["linking"])
    expected = dict(reference.attrs["params"]["linking"])
    if linking.pop("search_range_from", None) == "measured":  # no roller speed involved
        assert linking.pop("v0_um_s") is None and linking.pop("expected_step_px") is None
        del expected["v0_um_s"], expected["expected_step_px"]
    assert linking == expected


def _walkers(n_walkers, n_frames, seed, drop=0.1, skip=()):
    """Persistent random walkers at ~1.3 px per frame, some positions lost, some frames empty."""
    rng = np.random.default_rng(seed)
    heading = rng.uniform(0, 2 * np.pi, n_walkers)
    position = rng.uniform(0, 200, (n_walkers, 2))
    rows = []
    for frame in range(n_frames):
        heading += rng.normal(0, 0.2, n_walkers)
        position += 1.3 * np.column_stack([np.cos(heading), np.sin(heading)])
        seen = rng.random(n_walkers) > drop
        if frame in skip:
            continue
        for x, y in position[seen]:
            rows.append((y, x, *rng.uniform(1, 100, 6), frame))
    features = pd.DataFrame(rows, columns=COLUMNS)
    return features.astype({"frame": np.int64})


def _write(features, path, chunk_frames):
    with FeatureFile(path) as store:
        for start in range(0, int(features["frame"].max()) + 1, chunk_frames):
            chunk = features["frame"].between(start, start + chunk_frames - 1)
            store.append(features.loc[chunk])
    return store


@pytest.mark.parametrize(
    ("predict", "memory", "min_length"),
    [(None, 3, 10), (None, 0, 1), ("nearest_velocity", 3, 10), ("nearest_velocity", 1, 5)],
)
def test_feature_file_links_as_in_memory(tmp_path, predict, memory, min_length):
    features = _walkers(30, 150, seed=1, skip={40, 41, 97})
    store = _write(features, tmp_path / "features.parquet", chunk_frames=16)
    assert store.n_rows == len(features)
    options = dict(
        pixel_size_um=PIXEL_UM,
        fps=FPS,
        memory=memory,
        predict=predict,
        min_length=min_length,
        shape=(200, 200),
        source="walkers",
    )
    streamed = link_feature_file(tmp_path / "features.parquet", **options)
    reference = link_features(features, **options)
    assert reference["particle"].nunique() > 30  # losses split some tracks...
    if min_length > 1:  # ... and stubs were dropped
        assert (
            reference["particle"].nunique()
            < link_features(features, **{**options, "min_length": 1})["particle"].nunique()
        )
    _assert_same_table(streamed, reference)


def test_feature_file_rejects_out_of_order_chunks(tmp_path):
    features = _walkers(5, 20, seed=2, drop=0.0)
    with FeatureFile(tmp_path / "f.parquet") as store:
        store.append(features[features["frame"] >= 10])
        with pytest.raises(InputError, match="frame order"):
            store.append(features[features["frame"] < 10])


def test_empty_feature_file_gives_empty_table(tmp_path):
    with FeatureFile(tmp_path / "f.parquet"):
        pass
    with pytest.warns(UserWarning, match="no features to link"):
        table = link_feature_file(tmp_path / "f.parquet", pixel_size_um=PIXEL_UM, fps=FPS)
    assert len(table) == 0 and list(table.columns[:4]) == ["particle", "frame", "x", "y"]


@pytest.fixture(scope="module")
def movie(tmp_path_factory):
    size_px, n_frames, seed = 192, 120, 30
    field = (size_px * PIXEL_UM, size_px * PIXEL_UM)
    posts = movie_lattice(field, rho_pi_b2=0.45, seed=seed)
    motion = roller_motion(
        12, n_frames, fps=FPS, field_um=field, lattice=posts, v0_um_s=240.0, seed=seed + 1
    )
    path = tmp_path_factory.mktemp("stream") / "movie.tif"
    render_movie(
        motion,
        posts,
        path,
        pixel_size_um=PIXEL_UM,
        fps=FPS,
        shape=(size_px, size_px),
        snr=4.0,
        seed=seed + 2,
        progress=False,
    )
    return path


@pytest.mark.parametrize("predict", [None, "nearest_velocity"])
def test_track_movie_equals_in_memory_linking(movie, predict):
    frames = [*range(0, 50), *range(56, 120)]  # a gap of 6 frames: memory must see it
    with open_movie(movie) as handle:
        minmass = auto_minmass(handle, diameter=7)
    streamed = track_movie(
        movie,
        PIXEL_UM,
        FPS,
        minmass=minmass,
        frames=frames,
        predict=predict,
        processes=1,
        chunk_size=16,
        progress=False,
    )
    detection = streamed.attrs["params"]["detection"]
    assert detection["diameter"] == 7  # measured in the movie: the rollers' size
    features = locate_frames(
        movie,
        diameter=7,
        minmass=minmass,
        separation=detection["separation"],
        frames=frames,
        progress=False,
    )
    reference = link_features(
        features,
        pixel_size_um=PIXEL_UM,
        fps=FPS,
        search_range_px=streamed.attrs["params"]["linking"]["search_range_px"],
        predict=predict,
        shape=(192, 192),
        source=str(movie),
    )
    assert reference["particle"].nunique() >= 10
    _assert_same_table(streamed, reference)
