"""Frames from anywhere (issue 15 item 5) and the movie-reading edges of issue 14
(items 3, 4, 10): sequences, globs, BMP/JPEG folders, OME-TIFF and ImageJ hyperstacks by
their axes, calibration from the file, camera files' optional readers, NaN pixels,
dropped frames in numbered folders, mixed frame sizes, truncated TIFFs."""

from __future__ import annotations

import sys
import warnings

import cv2
import numpy as np
import pytest
import tifffile
from _beads import brownian_tracks, render
from rollers.tracking import open_movie, track_movie
from rollers.tracking.io import SequenceMovie

from rollers.cli import main
from rollers.core import InputError

SHAPE = (96, 96)


@pytest.fixture(scope="module")
def bead_frames():
    truth = brownian_tracks(12, 30, SHAPE, diffusion_px2=0.1, seed=21)
    return render(truth, SHAPE, spot="airy", size_px=4.0, seed=22)  # (30, 96, 96) uint8


def _stack(n=6, shape=(20, 24), dtype=np.uint16, seed=0):
    return np.random.default_rng(seed).integers(1, 200, (n, *shape)).astype(dtype)


# --------------------------------------------------------------------------- sequences


def test_lists_dask_imageio_and_pims_readers(tmp_path):
    frames = _stack()
    for source in (list(frames), tuple(frames)):
        movie = open_movie(source)
        assert isinstance(movie, SequenceMovie) and movie.n_frames == 6
        np.testing.assert_array_equal(movie[3], frames[3])
    import dask.array as da

    lazy = open_movie(da.from_array(frames, chunks=(1, 20, 24)))
    np.testing.assert_array_equal(np.stack(list(lazy)), frames)
    import imageio.v2 as imageio

    path = tmp_path / "stack.tif"
    with tifffile.TiffWriter(path) as writer:  # pages written one by one: imageio's frames
        for frame in frames:
            writer.write(frame, contiguous=False)
    with imageio.get_reader(path) as reader:  # len() and get_data(), no []
        np.testing.assert_array_equal(open_movie(reader)[5], frames[5])
    pims = pytest.importorskip("pims")
    for k, frame in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"p_{k}.png"), frame)
    with warnings.catch_warnings():  # pims reads PNGs through skimage.io's old plugins
        warnings.simplefilter("ignore", FutureWarning)
        sequence = pims.open(str(tmp_path / "p_*.png"))
        np.testing.assert_array_equal(open_movie(sequence)[2], frames[2])


def test_track_movie_takes_a_list_of_frames(bead_frames):
    tracks = track_movie(list(bead_frames), 0.35, 24.0, invert=True, progress=False)
    assert tracks["particle"].nunique() >= 8 and tracks.attrs["source"] == "<list>"


def test_glob_patterns_and_bmp_jpeg_folders(tmp_path):
    frames = _stack(dtype=np.uint8, shape=(32, 40))
    for suffix in (".bmp", ".jpg"):
        folder = tmp_path / suffix[1:]
        folder.mkdir()
        for k, frame in enumerate(frames):
            cv2.imwrite(str(folder / f"img{k}{suffix}"), frame)
        (folder / "notes.txt").write_text("not a frame")
        with open_movie(folder) as movie:
            assert movie.n_frames == 6 and movie.shape == (32, 40)
            tolerance = 0 if suffix == ".bmp" else 40  # JPEG is lossy
            assert np.abs(movie[4].astype(int) - frames[4]).mean() <= tolerance
        with open_movie(str(folder / f"img[0-2]{suffix}")) as subset:
            assert subset.n_frames == 3
    with pytest.raises(InputError, match="matches no frame file"):
        open_movie(str(tmp_path / "nothing_*.png"))
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "a.txt").write_text("x")
    with pytest.raises(InputError, match=r"no frames: no \.png/"):
        open_movie(empty)


# --------------------------------------------------------------------------- hyperstacks


def test_ome_tiff_time_and_channels_with_calibration(tmp_path):
    data = _stack(n=10).reshape(5, 2, 20, 24)  # T x C
    path = tmp_path / "m.ome.tif"
    meta = {"axes": "TCYX", "PhysicalSizeX": 0.35, "PhysicalSizeY": 0.35}
    meta |= {"TimeIncrement": 0.05, "TimeIncrementUnit": "s"}
    tifffile.imwrite(path, data, ome=True, metadata=meta)
    with pytest.raises(InputError, match=r"2 channels .* --channel 0\.\.1"):
        open_movie(path)
    with open_movie(path, channel=1) as movie:
        assert movie.n_frames == 5  # not 10 interleaved frames
        np.testing.assert_array_equal(np.stack(list(movie)), data[:, 1])
        assert movie.pixel_size_um == pytest.approx(0.35)
        assert movie.frame_interval_s == pytest.approx(0.05)
    with pytest.raises(InputError, match="--channel 2 out of range"):
        open_movie(path, channel=2)


def test_imagej_hyperstack_z_refused_unless_a_plane_is_chosen(tmp_path):
    data = _stack(n=12).reshape(4, 3, 20, 24)  # T x Z
    path = tmp_path / "tz.tif"
    tifffile.imwrite(
        path,
        data,
        imagej=True,
        resolution=(1 / 0.5, 1 / 0.5),
        metadata={"axes": "TZYX", "finterval": 0.1, "unit": "um"},
    )
    with pytest.raises(InputError, match=r"3 Z planes .* --z 0\.\.2"):
        open_movie(path)
    with open_movie(path, z=2) as movie:
        assert movie.n_frames == 4
        np.testing.assert_array_equal(movie[3], data[3, 2])
        assert movie.pixel_size_um == pytest.approx(0.5)
        assert movie.frame_interval_s == pytest.approx(0.1)
    z_only = tmp_path / "z.tif"
    tifffile.imwrite(z_only, data[0], imagej=True, metadata={"axes": "ZYX"})
    with pytest.raises(InputError, match="Z stack of 3 planes without a time axis"):
        open_movie(z_only)


def test_rgb_channel_choice(tmp_path):
    rgb = np.zeros((3, 10, 12, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 10, 100, 200
    path = tmp_path / "rgb.tif"
    tifffile.imwrite(path, rgb, photometric="rgb")
    with open_movie(path) as luma, open_movie(path, channel=1) as green:
        assert luma[0][0, 0] == round(0.299 * 10 + 0.587 * 100 + 0.114 * 200)
        assert np.all(green[0] == 100)
    with pytest.raises(InputError, match="channel 3"):
        open_movie(list(rgb), channel=3)[0]


def test_calibration_from_the_file_and_disagreement(tmp_path, bead_frames, capsys):
    path = tmp_path / "beads.ome.tif"
    meta = {"axes": "TYX", "PhysicalSizeX": 0.35, "TimeIncrement": 1 / 24}
    tifffile.imwrite(path, bead_frames, ome=True, metadata=meta)
    tracks = track_movie(path, invert=True, processes=1, progress=False)
    assert tracks.attrs["pixel_size"] == pytest.approx(0.35)
    assert tracks.attrs["fps"] == pytest.approx(24.0)
    with pytest.warns(UserWarning, match=r"--pixel-size 0\.5 disagrees with the file's"):
        track_movie(path, 0.5, invert=True, processes=1, progress=False)
    plain = tmp_path / "plain.tif"
    tifffile.imwrite(plain, bead_frames)
    out = tmp_path / "t.parquet"
    assert main(["track", str(plain), "--fps", "24", "--invert", "-o", str(out), "-q"]) == 2
    assert "does not record its pixel size; give --pixel-size" in capsys.readouterr().err
    assert not out.exists()


# --------------------------------------------------------------------------- camera files


@pytest.mark.parametrize(
    ("suffix", "module", "extra"),
    [(".cine", "pims", "camera"), (".seq", "pims", "camera"), (".nd2", "nd2", "nd2"),
     (".czi", "czifile", "czi")],
)  # fmt: skip
def test_camera_files_name_the_extra_when_the_reader_is_missing(
    tmp_path, monkeypatch, suffix, module, extra
):
    """No installed library writes these formats: the missing-reader path is what runs."""
    path = tmp_path / f"movie{suffix}"
    path.write_bytes(b"\0" * 64)
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(InputError, match=rf"pip install 'rollers\[{extra}\]'"):
        open_movie(path)


def test_camera_file_through_pims(tmp_path, monkeypatch, bead_frames):
    """The pims adapter on a stand-in reader (pims cannot write .cine)."""
    import types

    class Reader(list):
        frame_rate = 250.0

    fake = types.SimpleNamespace(open=lambda path: Reader(bead_frames))
    monkeypatch.setitem(sys.modules, "pims", fake)
    path = tmp_path / "movie.cine"
    path.write_bytes(b"\0")
    with open_movie(path) as movie:
        assert movie.n_frames == 30 and movie.frame_interval_s == pytest.approx(1 / 250)
        np.testing.assert_array_equal(movie[7], bead_frames[7])


def _fake_nd2(stack: np.ndarray, axes: str, pixel_size_um: float):
    """A stand-in for the nd2 package's ND2File API (nd2 cannot write .nd2 files)."""
    import types

    class ND2File:
        def __init__(self, path):
            self.sizes = dict(zip(axes, stack.shape, strict=True))  # ordered, as nd2's

        def to_dask(self):
            return stack

        def voxel_size(self):
            return types.SimpleNamespace(x=pixel_size_um, y=pixel_size_um, z=1.0)

        def close(self):
            pass

    return types.SimpleNamespace(ND2File=ND2File)


def _fake_czifile(stack: np.ndarray, axes: str):
    """A stand-in for czifile's CziFile API (czifile cannot write .czi files)."""
    import types

    class CziFile:
        def __init__(self, path):
            self.axes = axes

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def asarray(self, out=None):
            return stack

    return types.SimpleNamespace(CziFile=CziFile)


def test_nd2_file_read_by_its_axes_with_its_pixel_size(tmp_path, monkeypatch, bead_frames):
    stack = np.stack([bead_frames, 255 - bead_frames], axis=1)  # T C Y X
    monkeypatch.setitem(sys.modules, "nd2", _fake_nd2(stack, "TCYX", 0.35))
    path = tmp_path / "movie.nd2"
    path.write_bytes(b"\0")
    with pytest.raises(InputError, match="--channel"):
        open_movie(path)
    with open_movie(path, channel=1) as movie:
        assert movie.n_frames == 30 and movie.shape == bead_frames.shape[1:]
        assert movie.pixel_size_um == pytest.approx(0.35)
        np.testing.assert_array_equal(movie[7], 255 - bead_frames[7])


def test_czi_file_read_by_its_axes_z_refused_unless_chosen(tmp_path, monkeypatch, bead_frames):
    stack = np.stack([bead_frames, bead_frames // 2, bead_frames // 3], axis=1)[..., None]
    monkeypatch.setitem(sys.modules, "czifile", _fake_czifile(stack, "TZYX0"))
    path = tmp_path / "movie.czi"
    path.write_bytes(b"\0")
    with pytest.raises(InputError, match="--z"):
        open_movie(path)
    with open_movie(path, z=2) as movie:
        assert movie.n_frames == 30 and movie.shape == bead_frames.shape[1:]
        np.testing.assert_array_equal(movie[4], bead_frames[4] // 3)


# --------------------------------------------------------------------------- issue 14


def test_one_nan_pixel_per_frame_is_an_error_naming_it(tmp_path, bead_frames):
    frames = bead_frames.astype(np.float32)
    frames[:, 5, 7] = np.nan
    path = tmp_path / "nan.tif"
    tifffile.imwrite(path, frames)
    with pytest.raises(InputError, match=r"frame 0: 1 NaN or infinite pixel\(s\), first at row 5"):
        track_movie(path, 0.35, 24.0, invert=True, processes=1, progress=False)


def test_dropped_frame_in_a_numbered_folder_is_a_gap(tmp_path, bead_frames):
    for k, frame in enumerate(bead_frames):
        if k != 15:
            cv2.imwrite(str(tmp_path / f"frame_{k:03d}.png"), frame)
    with open_movie(tmp_path) as movie:
        assert movie.n_frames == 29 and movie.number_of(15) == 16
    tracks = track_movie(tmp_path, 0.35, 24.0, invert=True, processes=1, progress=False)
    frames = set(tracks["frame"])
    assert 15 not in frames and {14, 16, 29} <= frames
    subset = track_movie(
        tmp_path, 0.35, 24.0, invert=True, frames=(10, 20), processes=1, progress=False
    )
    assert set(subset["frame"]) == set(range(10, 20)) - {15}


def test_mixed_frame_sizes_name_the_first_changed_frame(tmp_path, bead_frames):
    for k, frame in enumerate(bead_frames):
        image = frame if k < 15 else cv2.resize(frame, (80, 80))
        cv2.imwrite(str(tmp_path / f"f{k:02d}.png"), image)
    with pytest.raises(InputError, match=r"f15\.png \(frame 15\): shape \(80, 80\)"):
        track_movie(tmp_path, 0.35, 24.0, invert=True, processes=1, progress=False)


def test_truncated_tiff_says_truncated(tmp_path):
    for options in ({}, {"imagej": True}, {"ome": True}):
        path = tmp_path / "t.tif"
        tifffile.imwrite(path, _stack(n=6, shape=(64, 64)), **options)
        data = path.read_bytes()
        path.write_bytes(data[: len(data) - 3 * 64 * 64 * 2])
        with pytest.raises(InputError, match="truncated") as error:
            with open_movie(path) as movie:
                list(movie)
        assert "list index" not in str(error.value)
