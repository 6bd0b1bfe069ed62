"""The fast detection engine against trackpy.locate, parameters, bad frames, the CLI."""

import warnings

import numpy as np
import pandas as pd
import pytest
import tifffile
from rollers.simulate.movie import movie_lattice, render_movie, roller_motion
from rollers.tracking import (
    annotate_frame,
    default_diameter,
    detection_params,
    locate,
    locate_frames,
    suggest_minmass,
)
from rollers.tracking.detect import _percentile_nonzero
from scipy.spatial import cKDTree

from rollers.cli import main
from rollers.core import InputError

_TRUTH = {}


@pytest.fixture(scope="module")
def movie(tmp_path_factory):
    field = (256 * 1.15, 256 * 1.15)
    posts = movie_lattice(field, rho_pi_b2=0.45, seed=3)
    motion = roller_motion(20, 12, field_um=field, lattice=posts, seed=4)
    path = tmp_path_factory.mktemp("detect") / "m.tif"
    truth = render_movie(
        motion,
        posts,
        path,
        pixel_size_um=1.15,
        fps=188,
        shape=(256, 256),
        snr=6,
        seed=5,
        progress=False,
    )
    _TRUTH[str(path)] = truth
    return path


def _agreement(a, b, tol=0.01):
    """Fraction of a's features with a b feature within tol px."""
    if len(a) == 0:
        return 1.0 if len(b) == 0 else 0.0
    distance, _ = cKDTree(b[["y", "x"]].to_numpy()).query(a[["y", "x"]].to_numpy())
    return float(np.mean(distance < tol))


@pytest.mark.parametrize(
    "options",
    [
        {"minmass": 0},
        {"minmass": 100},
        {"minmass": 50, "separation": 5, "percentile": 30},
        {"minmass": 50, "noise_size": 1.5, "smoothing_size": 11},
        {"minmass": 50, "topn": 5, "maxsize": 2.0},
        {"minmass": 0, "threshold": 5},
    ],
)
def test_fast_engine_gives_trackpy_features(movie, options):
    frame = tifffile.imread(movie, key=6)
    theirs = locate(frame, 7, engine="trackpy", **options)
    ours = locate(frame, 7, engine="fast", **options)  # float64, the default
    assert len(ours) == len(theirs) > 0
    assert _agreement(theirs, ours, 1e-5) == 1.0
    fast = locate(frame, 7, engine="fast", precision="float32", **options)
    assert _agreement(theirs, fast, 0.01) >= 0.995
    # Same to rounding for sigma = 1; other widths differ in the last bits of the low-pass,
    # which moves the integer rounding of a few band-pass pixels (1e-6 relative).
    if options.get("noise_size", 1) == 1:
        pd.testing.assert_frame_equal(ours, theirs, rtol=1e-9)
    else:
        np.testing.assert_allclose(ours[["y", "x"]], theirs[["y", "x"]], atol=1e-4, rtol=0)
        np.testing.assert_allclose(ours["mass"], theirs["mass"], rtol=1e-4)


def _blob_frame(bit_depth: int, seed: int, size: int = 256, n_blobs: int = 60) -> np.ndarray:
    """Gaussian blobs (sigma 1 px) on a gradient, Poisson and read noise: drawn here, not by
    the project's renderer. 12-bit frames are stored as uint16."""
    rng = np.random.default_rng(seed)
    gain = {8: 0.2, 12: 1.0, 16: 48.0}[bit_depth]
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    photons = 100 + 150 * xx / size + 80 * yy / size
    for y, x, amplitude in zip(
        *rng.uniform(4, size - 4, (2, n_blobs)), rng.uniform(300, 900, n_blobs), strict=True
    ):
        photons += amplitude * np.exp(-((yy - y) ** 2 + (xx - x) ** 2) / 2)
    adu = rng.poisson(photons) * gain + rng.normal(0, 3 * max(gain, 0.5), photons.shape)
    adu = np.clip(np.rint(adu), 0, 2**bit_depth - 1)
    return adu.astype(np.uint8 if bit_depth == 8 else np.uint16)


@pytest.mark.parametrize("bit_depth", [8, 12, 16])
@pytest.mark.parametrize(
    "diameter, options",
    [
        (7, {"minmass": 0}),
        (7, {"minmass": 300}),
        (5, {"minmass": 0}),  # an even dilation box (8 px)
        (7, {"minmass": 0, "noise_size": 1.5, "smoothing_size": 11}),  # a 13-tap kernel
        (9, {"minmass": 0, "separation": 6, "percentile": 50, "invert": True}),
        (7, {"minmass": 100, "topn": 20, "maxsize": 1.6}),
    ],
)
def test_fast_engine_is_trackpy_bit_for_bit(bit_depth, diameter, options):
    """Issue 15 item 6: float64 (the default) gives trackpy's features exactly."""
    import trackpy

    frame = _blob_frame(bit_depth, seed=bit_depth)
    options = dict(options)
    if "minmass" in options and bit_depth != 12:
        options["minmass"] *= {8: 0.2, 16: 48.0}[bit_depth]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # trackpy's note on invert
        theirs = trackpy.locate(frame, diameter, **options).reset_index(drop=True)
    ours = locate(frame, diameter, **options)
    assert len(theirs) > 5
    exact = ["y", "x", "mass", "size", "ecc", "signal", "raw_mass"]
    pd.testing.assert_frame_equal(ours[exact], theirs[exact], check_exact=True)
    np.testing.assert_allclose(ours["ep"], theirs["ep"], rtol=1e-12)


def test_float32_precision_is_an_option_close_to_trackpy():
    frames = [_blob_frame(8, seed) for seed in range(3)]
    for frame in frames:
        theirs = locate(frame, 7, engine="trackpy", minmass=0)
        ours = locate(frame, 7, minmass=0, precision="float32")
        assert _agreement(theirs, ours, 0.01) >= 0.995
    with pytest.raises(InputError, match="precision"):
        locate(frames[0], 7, precision="float16")


@pytest.mark.parametrize("kind", ["uint8", "float", "invert", "diameter5"])
def test_fast_engine_other_images(movie, kind):
    frame = tifffile.imread(movie, key=2)
    diameter, options = 7, {"minmass": 20}
    if kind == "uint8":
        frame = (frame // 2).astype(np.uint8)
    elif kind == "float":
        frame = frame.astype(np.float64) / 1000
        options = {"minmass": 0.05}
    elif kind == "invert":
        frame = (frame.max() - frame).astype(np.uint16)
        options["invert"] = True
    else:
        diameter = 5
    theirs = locate(frame, diameter, engine="trackpy", **options)
    ours = locate(frame, diameter, engine="fast", **options)
    assert len(theirs) > 0
    assert len(ours) == len(theirs)
    assert _agreement(theirs, ours, 0.01) >= 0.995


def test_float32_precision_agrees_within_hundredth_of_pixel(movie):
    matched = []
    for key in range(12):
        frame = tifffile.imread(movie, key=key)
        theirs = locate(frame, 7, engine="trackpy", minmass=0)
        ours = locate(frame, 7, engine="fast", minmass=0, precision="float32")
        matched.append(_agreement(theirs, ours, 0.01))
    assert np.mean(matched) >= 0.995


def test_percentile_from_histogram_matches_numpy():
    from trackpy.find import percentile_threshold

    rng = np.random.default_rng(1)
    for _ in range(100):
        image = (rng.random((40, 30)) ** 3 * rng.integers(2, 60000)).astype(np.uint16)
        q = rng.uniform(0, 100)
        assert _percentile_nonzero(image, q) == percentile_threshold(image, q)


def test_default_parameters_from_physical_sizes():
    assert default_diameter(4.8, 1.15) == 7
    assert default_diameter(4.8, 0.5) == 13
    params = detection_params(pixel_size_um=1.15)
    assert params["diameter"] == 7 and params["percentile"] == 64
    with pytest.raises(InputError, match="unknown detection parameter"):
        detection_params(pixel_size_um=1.15, minmas=3)
    with pytest.raises(InputError, match="odd"):
        locate(np.zeros((20, 20), np.uint8), 6)
    with pytest.raises(InputError, match="engine"):
        locate(np.zeros((20, 20), np.uint8), 5, engine="gpu")
    with pytest.raises(InputError, match="2-D"):
        locate(np.zeros((2, 20, 20), np.uint8), 5)


@pytest.mark.parametrize("engine", ["fast", "trackpy"])
def test_black_frame_gives_no_features_and_a_warning(engine):
    with pytest.warns(UserWarning):
        found = locate(np.zeros((64, 64), np.uint16), 7, engine=engine)
    assert len(found) == 0 and list(found.columns)[-1] == "frame"


def test_all_black_movie_gives_empty_table_and_warning(tmp_path):
    path = tmp_path / "black.tif"
    tifffile.imwrite(path, np.zeros((4, 32, 32), np.uint16), photometric="minisblack")
    with pytest.warns(UserWarning, match="no features"):
        found = locate_frames(path, diameter=7, progress=False)
    assert len(found) == 0
    from rollers.tracking import link_features

    with pytest.warns(UserWarning, match="empty"):
        table = link_features(found, pixel_size_um=1.15, fps=188)
    assert len(table) == 0 and table.attrs["length_unit"] == "px"


def test_parallel_chunks_equal_single_process(movie):
    one = locate_frames(movie, diameter=7, minmass=50, processes=1, chunk_size=5, progress=False)
    two = locate_frames(movie, diameter=7, minmass=50, processes=2, chunk_size=3, progress=False)
    pd.testing.assert_frame_equal(one, two)
    assert sorted(one["frame"].unique()) == list(range(12))


def test_suggest_minmass_separates_rollers_from_noise(movie):
    frame = tifffile.imread(movie, key=0)
    everything = locate(frame, 7, minmass=0)
    cut = suggest_minmass(everything)
    kept = locate(frame, 7, minmass=cut)
    from rollers.tracking.evaluate import detection_score

    truth = _TRUTH[str(movie)].loc[lambda t: t["frame"] == 0]
    score = detection_score(kept, truth, (256, 256))
    assert score.n_truth >= 8 and score.recall == 1.0 and score.precision == 1.0, score


def test_annotate_frame_and_cli_preview(movie, tmp_path):
    png = tmp_path / "preview.png"
    features, picture = annotate_frame(movie, 3, png, pixel_size_um=1.15)
    assert png.exists() and picture.shape == (256, 256, 3) and len(features) > 5
    out = tmp_path / "cli.png"
    code = main(
        [
            "track",
            str(movie),
            "--pixel-size",
            "1.15",
            "--fps",
            "188",
            "--preview",
            "3",
            "-o",
            str(out),
        ]
    )
    assert code == 0 and out.exists()


def test_cli_track_writes_table_and_reports_bad_input(movie, tmp_path, capsys):
    from rollers.analysis import read_table

    out = tmp_path / "tracks.parquet"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(
            [
                "track",
                str(movie),
                "--pixel-size",
                "1.15",
                "--fps",
                "188",
                "--min-length",
                "5",
                "--processes",
                "1",
                "--no-progress",
                "-o",
                str(out),
            ]
        )
    assert code == 0
    table = read_table(out)
    assert table.attrs["length_unit"] == "px" and table["particle"].nunique() >= 10
    code = main(
        [
            "track",
            str(tmp_path / "missing.tif"),
            "--pixel-size",
            "1.15",
            "--fps",
            "188",
            "-o",
            str(out),
        ]
    )
    assert code == 2 and "no such file" in capsys.readouterr().err
    code = main(
        [
            "track",
            str(movie),
            "--pixel-size",
            "1.15",
            "--fps",
            "188",
            "--diameter",
            "6",
            "-o",
            str(tmp_path / "t2.parquet"),
        ]
    )
    assert code == 2 and not (tmp_path / "t2.parquet").exists()


def test_cli_refine_disc_moves_features_and_is_recorded(movie, tmp_path):
    from rollers.analysis import read_table

    tables = {}
    for refine in (None, "disc"):
        out = tmp_path / f"tracks_{refine}.parquet"
        extra = ["--refine", refine] if refine else []
        args = ["track", str(movie), "--pixel-size", "1.15", "--fps", "188"]
        args += ["--processes", "1", "--no-progress", "--min-length", "5", "-o", str(out)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert main(args + extra) == 0
        tables[refine] = read_table(out)
    assert tables["disc"].attrs["params"]["detection"]["refine"] == "disc"
    moved = np.hypot(
        tables["disc"]["x"].to_numpy() - tables[None]["x"].to_numpy(),
        tables["disc"]["y"].to_numpy() - tables[None]["y"].to_numpy(),
    )
    assert len(tables["disc"]) == len(tables[None]) and 0 < np.median(moved) < 0.5
    png = tmp_path / "refined.png"
    preview = ["track", str(movie), "--pixel-size", "1.15", "--fps", "188"]
    assert main([*preview, "--refine", "disc", "--preview", "3", "-o", str(png)]) == 0
    assert png.exists()
