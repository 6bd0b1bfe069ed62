"""Synthetic movies (simulate.movie): frames, noise model, truth table, formats, errors."""

import math

import numpy as np
import pandas as pd
import pytest
import tifffile
from rollers.analysis import make_table
from rollers.lattice import Lattice
from rollers.simulate.movie import render_movie
from rollers.simulate.roller_motion import movie_lattice, roller_motion
from rollers.tracking import open_movie

from rollers.cli import main
from rollers.core import InputError


def _still(n_frames=4, x_um=(20.0,), y_um=(20.0,)):
    rows = [
        {"particle": p, "frame": f, "x": x, "y": y}
        for p, (x, y) in enumerate(zip(x_um, y_um, strict=True))
        for f in range(n_frames)
    ]
    return make_table(pd.DataFrame(rows), length_unit="um", time_unit="s", dt=1 / 100)


def test_tiff_frames_truth_and_metadata(tmp_path):
    table = _still(x_um=(11.5, 30.0), y_um=(23.0, 10.0))
    path = tmp_path / "m.tif"
    truth = render_movie(
        table,
        None,
        path,
        pixel_size_um=1.0,
        fps=100,
        shape=(40, 48),
        snr=50,
        seed=1,
        progress=False,
    )
    stack = tifffile.imread(path)
    assert stack.shape == (4, 40, 48) and stack.dtype == np.uint16
    assert truth.attrs["length_unit"] == "px" and truth.attrs["time_unit"] == "frame"
    assert truth.attrs["pixel_size"] == 1.0 and truth.attrs["fps"] == 100
    assert len(truth) == 8 and set(truth.columns) >= {"source_particle", "brightness"}
    first = truth.loc[truth["frame"] == 0].sort_values("source_particle")
    np.testing.assert_allclose(first[["x", "y"]], [[11.5, 23.0], [30.0, 10.0]])
    # the brightest pixel sits on the roller
    row, col = np.unravel_index(stack[0].argmax(), stack[0].shape)
    assert min(np.hypot(col - 11.5, row - 23.0), np.hypot(col - 30.0, row - 10.0)) <= 1.5
    assert not list(tmp_path.glob(".*part*"))


def test_snr_definition_holds(tmp_path):
    """SNR = peak roller signal (e-) / sqrt(background e- + read noise^2)."""
    table = _still(n_frames=60, x_um=(20.0,), y_um=(20.0,))
    path = tmp_path / "snr.tif"
    render_movie(
        table,
        None,
        path,
        pixel_size_um=1.0,
        fps=100,
        shape=(40, 40),
        snr=8.0,
        brightness_spread=0.0,
        illumination_gradient=0.0,
        background_e=200,
        read_noise_e=10,
        exposure=0.0,
        offset_adu=0,
        seed=2,
        progress=False,
    )
    stack = tifffile.imread(path).astype(float)
    background = stack[:, :, 32:]  # far from the roller
    noise = background.std()
    assert noise == pytest.approx(math.sqrt(200 + 10**2), rel=0.03)
    peak = stack[:, 20, 20].mean() - background.mean()
    # the edge blur of the disc lowers the centre by erfc(a / (sqrt(2) sigma)) / 2, ~1e-4
    assert peak / noise == pytest.approx(8.0, rel=0.05)


@pytest.mark.parametrize(
    ("bits", "dtype", "top"), [(8, np.uint8, 255), (12, np.uint16, 4095), (16, np.uint16, 65535)]
)
def test_bit_depths(tmp_path, bits, dtype, top):
    path = tmp_path / f"b{bits}.tif"
    render_movie(
        _still(),
        None,
        path,
        pixel_size_um=1.0,
        fps=100,
        shape=(32, 32),
        bit_depth=bits,
        snr=50,
        seed=3,
        progress=False,
    )
    stack = tifffile.imread(path)
    assert stack.dtype == dtype and stack.max() <= top and stack.max() > stack.min()


def test_motion_blur_streaks_along_the_path(tmp_path):
    rows = [{"particle": 0, "frame": f, "x": 10.0 + 4.0 * f, "y": 16.0} for f in range(6)]
    table = make_table(pd.DataFrame(rows), length_unit="um", time_unit="s", dt=0.01)
    sharp, blurred = tmp_path / "s.tif", tmp_path / "b.tif"
    options = {
        "pixel_size_um": 1.0,
        "fps": 100,
        "shape": (32, 48),
        "seed": 4,
        "progress": False,
        "brightness_spread": 0.0,
        "read_noise_e": 0.0,
    }
    render_movie(table, None, sharp, exposure=0.0, snr=100, **options)
    render_movie(table, None, blurred, exposure=1.0, n_subframes=9, snr=100, **options)

    def spread(path):
        """Variance of the spot along x minus along y, px^2."""
        frame = tifffile.imread(path)[3].astype(float)
        image = frame[16 - 7 : 16 + 8, 22 - 7 : 22 + 8] - np.median(frame)
        image[image < 0.1 * image.max()] = 0  # keep the spot, not the background noise
        rows, cols = np.indices(image.shape)
        total = image.sum()
        var = [(image * (c - (image * c).sum() / total) ** 2).sum() / total for c in (cols, rows)]
        return var[0] - var[1]

    # a 4 px streak (exposure = one frame interval at 4 px/frame) adds 4^2/12 px^2 along x
    assert spread(sharp) == pytest.approx(0.0, abs=0.2)
    assert spread(blurred) == pytest.approx(16 / 12, abs=0.3)


def test_rollers_leaving_the_field_get_new_segments(tmp_path):
    rows = [
        {"particle": 0, "frame": f, "x": 30.0 - 6 * f + (12 * f if f > 6 else 0) * 0, "y": 10.0}
        for f in range(12)
    ]
    frame = pd.DataFrame(rows)
    frame.loc[frame["frame"] >= 8, "x"] = frame.loc[frame["frame"] >= 8, "x"] + 60  # re-enters
    table = make_table(frame, length_unit="um", time_unit="s", dt=0.01)
    truth = render_movie(
        table,
        None,
        tmp_path / "e.tif",
        pixel_size_um=1.0,
        fps=100,
        shape=(20, 40),
        seed=5,
        progress=False,
    )
    assert truth["particle"].nunique() == 2 and truth["source_particle"].nunique() == 1
    assert ((truth["x"] >= -0.5) & (truth["x"] < 39.5)).all()


def test_posts_drawn_faintly(tmp_path):
    posts = Lattice(centers=[[20.0, 20.0]], l=20.0, b=10.0, window=(0, 40, 0, 40), length_unit="um")
    path = tmp_path / "p.tif"
    render_movie(
        _still(x_um=(35.0,), y_um=(35.0,)),
        posts,
        path,
        pixel_size_um=1.0,
        fps=100,
        shape=(40, 40),
        illumination_gradient=0.0,
        post_contrast=0.2,
        seed=6,
        progress=False,
    )
    image = tifffile.imread(path).astype(float).mean(axis=0)
    inside, outside = image[17:23, 17:23].mean(), image[0:5, 0:5].mean()
    roller = image[35, 35]
    assert outside < inside < roller and (inside - outside) < 0.3 * (roller - outside)


@pytest.mark.parametrize("suffix", [".avi", ".mp4"])
def test_video_output(tmp_path, suffix):
    path = tmp_path / f"v{suffix}"
    with pytest.warns(UserWarning, match="8-bit"):
        render_movie(
            _still(n_frames=5),
            None,
            path,
            pixel_size_um=1.0,
            fps=100,
            shape=(32, 48),
            seed=7,
            progress=False,
        )
    with open_movie(path) as movie:
        assert movie.n_frames == 5 and movie.shape == (32, 48)


def test_bad_arguments_leave_no_file(tmp_path):
    path = tmp_path / "x.tif"
    with pytest.raises(InputError, match="bit_depth"):
        render_movie(_still(), None, path, pixel_size_um=1.0, fps=100, shape=(32, 32), bit_depth=10)
    with pytest.raises(InputError, match="must end in"):
        render_movie(_still(), None, tmp_path / "x.gif", pixel_size_um=1.0, fps=100, shape=(32, 32))
    with pytest.raises(InputError, match="pixel_size_um"):
        render_movie(_still(), None, path, pixel_size_um=0, fps=100, shape=(32, 32))
    assert not list(tmp_path.iterdir())


def test_roller_motion_speed_and_exclusion():
    field = (200.0, 200.0)
    posts = movie_lattice(field, rho_pi_b2=0.45, seed=8)
    table = roller_motion(
        15, 400, fps=188, field_um=field, lattice=posts, v0_um_s=240, D_rot=1.5, seed=9
    )
    assert table.attrs["length_unit"] == "um" and table.attrs["dt"] == pytest.approx(1 / 188)
    steps = table.groupby("particle")[["x", "y"]].diff().dropna()
    speed = np.hypot(steps["x"], steps["y"]) * 188
    assert np.median(speed) == pytest.approx(240, rel=0.01)
    assert speed.max() <= 240 * 1.001
    xy = table[["x", "y"]].to_numpy()
    nearest = np.min(
        np.hypot(*(xy[:, None, :] - posts.centers[None, :, :]).transpose(2, 0, 1)), axis=1
    )
    assert nearest.min() >= 10.0 + 2.4 - 1e-9  # never inside a post's hard core
    assert (table["x"] < 0).any() or (table["x"] > 200).any()  # rollers use the margin


def test_cli_synth(tmp_path):
    out = tmp_path / "s.tif"
    code = main(
        [
            "synth",
            "-o",
            str(out),
            "--shape",
            "64",
            "64",
            "--frames",
            "10",
            "--rollers",
            "3",
            "--no-progress",
        ]
    )
    assert code == 0 and out.exists() and (tmp_path / "s.truth.parquet").exists()
    assert tifffile.imread(out).shape == (10, 64, 64)


def test_simulated_motion_folds_the_periodic_box_into_the_field():
    from rollers.simulate.simulated_motion import simulated_motion

    motion = simulated_motion(6, 200, field_um=120.0, pixel_size_um=1.0, seed=5)
    table = motion.table
    assert table.attrs["length_unit"] == "um" and table.attrs["dt"] == pytest.approx(1 / 188)
    # Folded into the box moved by half a pixel: [-0.5, 119.5).
    assert table["x"].between(-0.5, 119.5).all() and table["y"].between(-0.5, 119.5).all()
    # Rollers leave and enter: more labels than rollers, 200 frames each in total.
    assert table["particle"].nunique() > 6 and len(table) == 6 * 200
    step = np.hypot(*(table.groupby("particle")[["x", "y"]].diff().dropna().to_numpy().T))
    # Constant speed v0: a chord is never longer than the arc, and barely shorter.
    assert step.max() <= 240.0 / 188 * (1 + 1e-6)
    assert np.median(step) == pytest.approx(240.0 / 188, rel=0.01)
    assert motion.lattice.box == (120.0, 120.0) and motion.posts.n >= motion.lattice.n
    assert motion.lattice.n * math.pi * 10.0**2 / 120.0**2 == pytest.approx(0.45, rel=0.5)
