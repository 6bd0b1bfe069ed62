"""Movie readers on every format, and clear errors on bad movies."""

import warnings

import cv2
import numpy as np
import pytest
import tifffile
from rollers.tracking import open_movie
from rollers.tracking.io import natural_key

from rollers.core import InputError


def _stack(n=5, shape=(24, 32), dtype=np.uint16, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(0, 200, (n, *shape)).astype(dtype)


def _write_tiff(path, frames, **kw):
    with tifffile.TiffWriter(path, bigtiff=kw.pop("bigtiff", False)) as writer:
        for frame in frames:
            writer.write(
                frame,
                contiguous=kw.get("contiguous", True),
                photometric="minisblack",
                compression=kw.get("compression"),
            )


@pytest.mark.parametrize("bigtiff", [False, True])
def test_tiff_stack_memory_mapped(tmp_path, bigtiff):
    frames = _stack()
    path = tmp_path / "s.tif"
    _write_tiff(path, frames, bigtiff=bigtiff)
    with open_movie(path) as movie:
        assert (movie.n_frames, movie.shape, movie.dtype) == (5, (24, 32), np.uint16)
        np.testing.assert_array_equal(movie.as_memmap(), frames)
        np.testing.assert_array_equal(movie[3], frames[3])
        np.testing.assert_array_equal(movie[-1], frames[4])
        np.testing.assert_array_equal(np.stack(list(movie)), frames)
        np.testing.assert_array_equal(np.stack(list(movie.iter_frames(1, 3))), frames[1:3])
        with pytest.raises(IndexError):
            movie[5]


def test_compressed_tiff_read_page_by_page(tmp_path):
    frames = _stack(dtype=np.uint8)
    path = tmp_path / "c.tiff"
    _write_tiff(path, frames, compression="zlib", contiguous=False)
    with open_movie(path) as movie:
        assert movie._contiguous is None and movie.n_frames == 5 and movie.dtype == np.uint8
        np.testing.assert_array_equal(movie[2], frames[2])


def test_colour_tiff_becomes_grey(tmp_path):
    rgb = np.zeros((3, 10, 12, 3), np.uint8)
    rgb[..., 1] = 100
    path = tmp_path / "rgb.tif"
    tifffile.imwrite(path, rgb, photometric="rgb")
    with open_movie(path) as movie:
        assert movie.shape == (10, 12) and movie.n_frames == 3
        assert np.all(movie[0] == round(0.587 * 100))


def test_truncated_tiff_names_file_and_frame(tmp_path):
    frames = _stack(n=6, shape=(64, 64))
    path = tmp_path / "t.tif"
    _write_tiff(path, frames)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 3 * 64 * 64 * 2])  # lose the last frames
    try:
        movie = open_movie(path)
    except InputError as error:
        assert "t.tif" in str(error)
        return
    with movie, pytest.raises(InputError, match=r"t\.tif frame \d"):
        for _ in movie:
            pass


def test_garbage_tiff_is_an_input_error(tmp_path):
    path = tmp_path / "bad.tif"
    path.write_bytes(b"not a tiff at all" * 10)
    with pytest.raises(InputError, match=r"bad\.tif"):
        open_movie(path)


def test_empty_and_single_frame_movies(tmp_path):
    single = tmp_path / "one.tif"
    tifffile.imwrite(single, _stack(n=1)[0])
    with pytest.raises(InputError, match="single frame"):
        open_movie(single)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="no frames"):
        open_movie(empty)
    with pytest.raises(InputError, match="no frames"):
        open_movie(np.zeros((0, 8, 8), np.uint8))


def test_wrong_dtype_and_unknown_format(tmp_path):
    with pytest.raises(InputError, match="pixel type"):
        open_movie(np.zeros((3, 8, 8), np.complex64))
    with pytest.raises(InputError, match="pixel type"):
        open_movie(np.zeros((3, 8, 8), bool))
    other = tmp_path / "movie.xyz"
    other.write_text("x")
    with pytest.raises(InputError, match="unknown movie format"):
        open_movie(other)
    with pytest.raises(InputError, match="no such file"):
        open_movie(tmp_path / "missing.tif")


@pytest.mark.parametrize("suffix", [".png", ".tif"])
def test_folder_of_frames_in_natural_order(tmp_path, suffix):
    frames = _stack(n=12, dtype=np.uint16)
    for k, frame in enumerate(frames):
        name = tmp_path / f"frame{k}{suffix}"
        if suffix == ".png":
            cv2.imwrite(str(name), frame)
        else:
            tifffile.imwrite(name, frame)
    with open_movie(tmp_path) as movie:
        assert movie.n_frames == 12 and movie.dtype == np.uint16
        np.testing.assert_array_equal(movie[10], frames[10])  # frame10 after frame9
        np.testing.assert_array_equal(np.stack(list(movie)), frames)


def test_folder_with_corrupt_or_mismatched_frame(tmp_path):
    frames = _stack(n=4, dtype=np.uint8)
    for k, frame in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"f{k:02d}.png"), frame)
    (tmp_path / "f02.png").write_bytes(b"\x89PNG broken")
    with open_movie(tmp_path) as movie, pytest.raises(InputError, match=r"f02\.png \(frame 2\)"):
        list(movie)
    cv2.imwrite(str(tmp_path / "f02.png"), np.zeros((5, 5), np.uint8))
    with open_movie(tmp_path) as movie, pytest.raises(InputError, match="but frame 0 is"):
        movie[2]


def test_natural_sort_key():
    names = ["img10.png", "img2.png", "img1.png", "Img3.png"]
    assert sorted(names, key=natural_key) == ["img1.png", "img2.png", "Img3.png", "img10.png"]


@pytest.mark.parametrize(("suffix", "fourcc"), [(".avi", "MJPG"), (".mp4", "mp4v")])
def test_video_reader(tmp_path, suffix, fourcc):
    path = tmp_path / f"v{suffix}"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 20.0, (64, 48))
    for k in range(8):
        frame = np.full((48, 64, 3), 20 * k + 10, np.uint8)
        writer.write(frame)
    writer.release()
    with open_movie(path) as movie:
        assert movie.n_frames == 8 and movie.shape == (48, 64) and movie.dtype == np.uint8
        sequential = list(movie)
        means = [float(frame.mean()) for frame in sequential]
        np.testing.assert_allclose(means, [20 * k + 10 for k in range(8)], atol=4)  # lossy
        for k in (5, 2):  # by index (seek back and forth): the same decoded frames
            np.testing.assert_allclose(movie[k], sequential[k], atol=2)


def test_truncated_video_names_frame(tmp_path):
    path = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (64, 48))
    for k in range(20):
        writer.write(np.full((48, 64, 3), 5 * k, np.uint8))
    writer.release()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            movie = open_movie(path)
        except InputError as error:
            assert "v.avi" in str(error)
            return
        with movie, pytest.raises(InputError, match=r"v\.avi frame \d+"):
            list(movie)
