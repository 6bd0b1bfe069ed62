"""Movie readers: frames from anywhere, one interface.

:func:`open_movie` takes TIFF stacks (BigTIFF, OME-TIFF and ImageJ hyperstacks read by
their axes), folders or glob patterns of PNG/TIFF/BMP/JPEG frames, AVI/MP4 videos, camera
and microscope files through their optional readers (Phantom ``.cine`` and Norpix ``.seq``
through pims, ND2, CZI: :mod:`tracking.camera`), numpy and dask arrays, and any indexable
sequence of 2-D frames (pims and imageio readers, lists).

Every reader knows its frame count, frame shape and dtype before reading a pixel, returns
2-D frames (a chosen ``channel``, or colour converted with the ITU-R 601 luma weights as
OpenCV does), streams frames in order (``for frame in movie``) or by index
(``movie[k]``), refuses NaN or infinite pixels, and names the file and the frame when
something is wrong. A reader also carries what the file says about the calibration
(:attr:`Movie.pixel_size_um`, :attr:`Movie.frame_interval_s`) and, for numbered files,
the frame number of each frame (:attr:`Movie.frame_numbers`). File readers are cheap to
reopen, so that worker processes open their own copy from :attr:`Movie.spec`.
"""

from __future__ import annotations

import glob
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
from rollers.tracking.frames import Movie, _check_dtype, _check_length, _choose
from rollers.tracking.picture import decode_picture, to_grey

from rollers.core import InputError

TIFF_SUFFIXES = (".tif", ".tiff")
VIDEO_SUFFIXES = (".avi", ".mp4", ".mov", ".mkv")
FRAME_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")
CAMERA_SUFFIXES = (".cine", ".seq", ".nd2", ".czi")
#: Length units of TIFF metadata, in um.
_LENGTH_UM = {
    "um": 1.0,
    "µm": 1.0,
    "\u03bcm": 1.0,
    "micron": 1.0,
    "microns": 1.0,
    "micrometer": 1.0,
    "nm": 1e-3,
    "mm": 1e3,
}
_TIME_S = {"s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "min": 60.0}


def open_movie(
    path: Any,
    *,
    channel: int | None = None,
    z: int | None = None,
) -> Movie:
    """Open a movie for reading, choosing the reader from what ``path`` is.

    Parameters
    ----------
    path : path-like, glob pattern, Movie, array or sequence of frames
        A TIFF stack (``.tif``/``.tiff``: multi-page, BigTIFF, OME-TIFF or ImageJ
        hyperstack, read by its axes: ``T`` is the frame axis); a folder of PNG, TIFF, BMP
        or JPEG frames, or a glob pattern matching them (``"run1/img_*.png"``), in
        natural order, numbered by the numbers in their names; a video (``.avi``,
        ``.mp4``, ...) read through OpenCV; a camera file (``.cine``, ``.seq`` through
        pims; ``.nd2``; ``.czi``), each through its optional extra; a numpy or dask array
        ``(n, height, width[, 3|4])``; any indexable sequence of 2-D frames (a pims or
        imageio reader, a list); or an open :class:`Movie` (returned as it is).
    channel : int, optional
        The channel to read (0-based) of a movie with a ``C`` axis or RGB(A) frames. A
        movie with several channels needs it; RGB frames without it are converted to
        luma (0.299 R + 0.587 G + 0.114 B).
    z : int, optional
        The focal plane (0-based) of a movie with a ``Z`` axis of several planes; required
        for such a movie.

    Returns
    -------
    Movie
        With ``n_frames``, ``shape`` and ``dtype`` known.

    Raises
    ------
    InputError
        Missing or unreadable file, unknown format, fewer than two frames, a channel or a
        plane needed or out of range, an optional reader not installed (naming the extra).
    """
    for name, value in (("channel", channel), ("z", z)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise InputError(f"{name} must be an integer >= 0, got {value!r}")
        if value is not None and value < 0:
            raise InputError(f"{name} must be an integer >= 0, got {value!r}")
    if isinstance(path, Movie):
        return path
    if isinstance(path, np.ndarray):
        return ArrayMovie(path, channel=channel)
    if isinstance(path, str | os.PathLike):
        return _open_path(os.fspath(path), channel, z)
    if hasattr(path, "__len__") and (hasattr(path, "__getitem__") or hasattr(path, "get_data")):
        return SequenceMovie(path, channel=channel)
    raise InputError(
        "a movie must be a file, a folder, a glob pattern, an array or an indexable sequence "
        f"of frames, got {type(path).__name__}"
    )


def _open_path(name: str, channel: int | None, z: int | None) -> Movie:
    if not os.path.exists(name) and any(c in name for c in "*?["):
        return FolderMovie(name, files=sorted(glob.glob(name), key=natural_key), channel=channel)
    if not os.path.exists(name):
        raise InputError(f"{name}: no such file or folder")
    if os.path.isdir(name):
        return FolderMovie(name, channel=channel)
    suffix = Path(name).suffix.lower()
    if suffix in TIFF_SUFFIXES:
        return TiffMovie(name, channel=channel, z=z)
    if suffix in VIDEO_SUFFIXES:
        return VideoMovie(name, channel=channel)
    if suffix in CAMERA_SUFFIXES:
        from rollers.tracking.camera import open_camera_file

        return open_camera_file(name, channel=channel, z=z)
    raise InputError(
        f"{name}: unknown movie format {suffix!r}; expected a TIFF stack "
        f"{list(TIFF_SUFFIXES)}, a video {list(VIDEO_SUFFIXES)}, a camera file "
        f"{list(CAMERA_SUFFIXES)}, a folder or a glob pattern of frames"
    )


def natural_key(name: str) -> list[Any]:
    """Sort key that orders embedded numbers by value (``frame2`` before ``frame10``)."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


# --------------------------------------------------------------------------- in memory


class ArrayMovie(Movie):
    """An in-memory stack ``(n, height, width)`` or ``(n, height, width, 3|4)``."""

    reopenable = False

    def __init__(self, frames: np.ndarray, *, channel: int | None = None) -> None:
        frames = np.asarray(frames)
        self.path = "<array>"
        if frames.ndim not in (3, 4):
            raise InputError(
                f"<array>: expected frames (n, height, width), got shape {frames.shape}"
            )
        self._frames = frames
        self._channel = channel
        self.n_frames = _check_length(self.path, frames.shape[0])
        first = self._read(0)
        self.shape = tuple(int(v) for v in first.shape)  # type: ignore[assignment]
        self.dtype = _check_dtype(self.path, frames.dtype)

    @property
    def spec(self) -> dict[str, Any]:
        raise InputError("an in-memory movie cannot be reopened in a worker process")

    def _read(self, index: int) -> np.ndarray:
        return to_grey(self._frames[index], name=f"<array> frame {index}", channel=self._channel)


class SequenceMovie(Movie):
    """Any indexable sequence of 2-D (or RGB) frames: pims and imageio readers, dask
    arrays, lists of arrays. Frames are fetched one at a time (``seq[k]``, or
    ``seq.get_data(k)`` for imageio's readers) and converted with ``numpy.asarray``."""

    reopenable = False

    def __init__(self, frames: Any, *, channel: int | None = None) -> None:
        self.path = f"<{type(frames).__name__}>"
        try:
            n_frames = len(frames)
        except TypeError as error:
            raise InputError(f"{self.path}: the sequence has no length ({error})") from None
        if not isinstance(n_frames, int) or n_frames < 0 or math.isinf(n_frames):
            raise InputError(f"{self.path}: the sequence has no finite length ({n_frames!r})")
        self._frames = frames
        self._channel = channel
        self.n_frames = _check_length(self.path, n_frames)
        first = self._read(0)
        self.shape = tuple(int(v) for v in first.shape)  # type: ignore[assignment]
        self.dtype = _check_dtype(self.path, first.dtype)
        rate = getattr(frames, "frame_rate", None)
        if isinstance(rate, int | float) and rate > 0:
            self.frame_interval_s = 1.0 / float(rate)

    @property
    def spec(self) -> dict[str, Any]:
        raise InputError("an in-memory movie cannot be reopened in a worker process")

    def _read(self, index: int) -> np.ndarray:
        name = f"{self.path} frame {index}"
        try:
            if hasattr(self._frames, "__getitem__"):
                frame = self._frames[index]
            else:
                frame = self._frames.get_data(index)
            frame = np.asarray(frame)
        except InputError:
            raise
        except Exception as error:  # readers raise many types on a bad frame
            raise InputError(f"{name}: cannot read the frame ({error})") from None
        frame = to_grey(frame, name=name, channel=self._channel)
        if getattr(self, "shape", None) is not None and frame.shape != self.shape:
            raise InputError(f"{name}: shape {frame.shape}, but frame 0 is {self.shape}")
        return frame


# --------------------------------------------------------------------------- TIFF


class TiffMovie(Movie):
    """A multi-page TIFF, BigTIFF, OME-TIFF or ImageJ hyperstack, read by its axes.

    The series' axes (tifffile) decide what a frame is: ``T`` is the frame axis (a plain
    stack of pages, ``Q``/``I``, counts as one); a ``C`` axis of several channels needs
    ``channel``, a ``Z`` axis of several planes needs ``z`` (a Z stack is not a movie);
    ``S`` (RGB samples) is converted to luma unless ``channel`` picks one. The pixel size
    and frame interval of OME and ImageJ metadata are read (:attr:`pixel_size_um`,
    :attr:`frame_interval_s`).

    Uncompressed contiguous stacks (what cameras and :func:`simulate.movie.render_movie`
    write) have every plane at a known offset: :meth:`as_memmap` gives the whole stack as
    a ``numpy.memmap``, and frames are read with one ``pread`` each (no tifffile
    overhead). Streaming deliberately does not go through the mapping: mapped pages stay
    resident and count towards the process memory, which would then grow with the movie
    length. Other stacks (compressed, tiled, scattered pages) are read page by page.
    """

    def __init__(self, path: str, *, channel: int | None = None, z: int | None = None) -> None:
        import tifffile

        self.path = path
        self._channel = channel
        self._z = z
        try:
            self._tiff = tifffile.TiffFile(path)
            series = self._tiff.series[0]
        except Exception as error:  # tifffile raises many types on corrupt files
            raise InputError(f"{path}: not a readable TIFF file ({error})") from None
        try:
            self._check_complete()
            self._read_layout(series)
            self.pixel_size_um, self.frame_interval_s = _tiff_calibration(self._tiff)
        except BaseException:
            self._tiff.close()  # a refused file is not left open
            raise

    @property
    def spec(self) -> dict[str, Any]:
        return {"path": self.path, "channel": self._channel, "z": self._z}

    def _check_complete(self) -> None:
        """A hyperstack whose header announces more planes than the file holds."""
        expected = None
        if self._tiff.is_imagej:
            expected = (self._tiff.imagej_metadata or {}).get("images")
        elif self._tiff.is_ome:
            pixels = _ome_pixels(self._tiff)
            if pixels:
                expected = int(np.prod([int(pixels.get(f"Size{a}", 1)) for a in "TCZ"]))
        pages = len(self._tiff.pages)
        if isinstance(expected, int) and expected > pages:
            raise InputError(
                f"{self.path}: the header announces {expected} planes, the file holds {pages} "
                "(truncated or damaged)"
            )

    def _read_layout(self, series: Any) -> None:
        path = self.path
        axes, shape = series.axes, tuple(int(v) for v in series.shape)
        colour = axes.endswith("S") and shape[-1] in (3, 4)
        plane_axes = axes[:-3] if colour else axes[:-2]
        plane_shape = shape[: len(plane_axes)]
        self._plane_shape = shape[len(plane_axes) :]  # (Y, X) or (Y, X, S)
        self._page_mode = False
        if not plane_axes:
            n_pages = len(self._tiff.pages)
            if n_pages <= 1:
                _check_length(path, 1)
            # One page per series (pages written separately): the pages are the frames.
            self._page_mode = True
            plane_axes, plane_shape = "I", (n_pages,)
        self._planes = _frame_planes(path, plane_axes, plane_shape, self._channel, self._z)
        channel_axis = "C" in plane_axes and plane_shape[plane_axes.index("C")] > 1
        self._sample_channel = None if channel_axis else self._channel
        self.n_frames = _check_length(path, len(self._planes))
        grey_shape = self._plane_shape[:2]
        self.shape = tuple(int(v) for v in grey_shape)  # type: ignore[assignment]
        self.dtype = _check_dtype(path, series.dtype)
        if self._sample_channel is not None and not colour:
            raise InputError(
                f"{path}: --channel {self._channel} asked, but the movie has one channel "
                f"(axes {axes})"
            )
        self._contiguous = None if self._page_mode else self._contiguous_layout(series)
        self._fd = os.open(path, os.O_RDONLY) if self._contiguous is not None else None

    def _contiguous_layout(self, series: Any) -> tuple[int, int, np.dtype] | None:
        """(offset, plane bytes, file dtype) of an uncompressed contiguous stack, else None."""
        offset = getattr(series, "dataoffset", None)
        if offset is None:
            return None
        dtype = np.dtype(self._tiff.byteorder + series.dtype.str[1:])
        plane_bytes = int(np.prod(self._plane_shape)) * dtype.itemsize
        n_planes = int(np.prod(series.shape)) * dtype.itemsize // plane_bytes
        if os.path.getsize(self.path) < offset + plane_bytes * n_planes:
            return None  # truncated: fall back to page reading, which names the frame
        return int(offset), plane_bytes, dtype

    def as_memmap(self) -> np.memmap:
        """The whole stack as a read-only ``numpy.memmap`` (contiguous stacks of one plane
        per frame only: a plain stack, or a hyperstack without channels or planes)."""
        if self._contiguous is None:
            raise InputError(f"{self.path}: not stored contiguously; cannot memory-map it")
        if not np.array_equal(self._planes, np.arange(self.n_frames)):
            raise InputError(f"{self.path}: frames are not consecutive planes; cannot map them")
        offset, _, dtype = self._contiguous
        return np.memmap(
            self.path,
            dtype=dtype,
            mode="r",
            offset=offset,
            shape=(self.n_frames, *self._plane_shape),
        )

    def _read(self, index: int) -> np.ndarray:
        name = f"{self.path} frame {index}"
        plane = int(self._planes[index])
        if self._contiguous is not None:
            offset, plane_bytes, dtype = self._contiguous
            frame = np.empty(self._plane_shape, dtype)
            got = os.preadv(self._fd, [memoryview(frame).cast("B")], offset + plane * plane_bytes)
            if got != plane_bytes:
                raise InputError(f"{name}: file ends inside the frame (truncated)")
        else:
            try:
                if self._page_mode:
                    frame = self._tiff.pages[plane].asarray()
                else:
                    frame = self._tiff.series[0].asarray(key=plane)
            except IndexError:
                raise InputError(
                    f"{name}: the file ends before this frame (truncated: the header "
                    f"describes {self.n_frames} frames)"
                ) from None
            except Exception as error:
                raise InputError(f"{name}: cannot read the frame ({error})") from None
            frame = np.asarray(frame)
            if frame.shape != self._plane_shape:
                raise InputError(
                    f"{name}: shape {frame.shape}, but the movie's frames are {self._plane_shape}"
                )
        if frame.dtype.byteorder not in ("=", "|"):
            frame = frame.astype(frame.dtype.newbyteorder("="))
        return to_grey(frame, name=name, channel=self._sample_channel)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self._tiff.close()


def _frame_planes(
    path: str, axes: str, shape: tuple[int, ...], channel: int | None, z: int | None
) -> np.ndarray:
    """Plane (page) index of each frame: ``T`` (or the one generic axis) runs, ``C`` and
    ``Z`` are fixed by ``channel`` and ``z``; anything else of size > 1 is refused."""
    sizes = dict(zip(axes, shape, strict=True))
    time_axis = "T" if "T" in sizes else None
    if time_axis is None:
        generic = [a for a in axes if a not in "CZ" and sizes[a] > 1]
        if len(generic) == 1:
            time_axis = generic[0]
        elif not generic and sizes.get("Z", 1) > 1:
            raise InputError(
                f"{path}: a Z stack of {sizes['Z']} planes without a time axis (axes {axes}): "
                "not a movie"
            )
    index: list[Any] = []
    for axis in axes:
        size = sizes[axis]
        if axis == time_axis:
            index.append(slice(None))
        elif axis == "C":
            index.append(_choose(path, "channel", "--channel", channel, size, axes))
        elif axis == "Z":
            index.append(_choose(path, "Z plane", "--z", z, size, axes))
        elif size == 1:
            index.append(0)
        else:
            raise InputError(
                f"{path}: axis {axis!r} of size {size} besides the time axis (axes {axes}); "
                "save the movie with one time axis"
            )
    planes = np.arange(int(np.prod(shape))).reshape(shape)
    return np.asarray(planes[tuple(index)]).reshape(-1)


def _ome_pixels(tiff: Any) -> dict[str, Any]:
    import tifffile

    try:
        image = tifffile.xml2dict(tiff.ome_metadata)["OME"]["Image"]
    except Exception:  # damaged or unusual OME XML: no calibration from it
        return {}
    image = image[0] if isinstance(image, list) else image
    return dict(image.get("Pixels", {}))


def _tiff_calibration(tiff: Any) -> tuple[float | None, float | None]:
    """(um per px, s per frame) from OME or ImageJ metadata; None where it is not said."""
    if tiff.is_ome:
        pixels = _ome_pixels(tiff)
        size = _positive(pixels.get("PhysicalSizeX"))
        unit = _LENGTH_UM.get(str(pixels.get("PhysicalSizeXUnit", "µm")))
        interval = _positive(pixels.get("TimeIncrement"))
        time_unit = _TIME_S.get(str(pixels.get("TimeIncrementUnit", "s")))
        return (
            size * unit if size and unit else None,
            interval * time_unit if interval and time_unit else None,
        )
    if tiff.is_imagej:
        meta = tiff.imagej_metadata or {}
        unit = _LENGTH_UM.get(str(meta.get("unit", "")).replace("\\u00B5", "µ"))
        pixel = None
        tag = tiff.pages[0].tags.get("XResolution")
        if unit and tag is not None:
            numerator, denominator = tag.value
            if numerator > 0 and denominator > 0:
                pixel = denominator / numerator * unit
        return pixel, _positive(meta.get("finterval"))
    return None, None


def _positive(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) and number > 0 else None


# --------------------------------------------------------------------------- frames


class FolderMovie(Movie):
    """Frames one image per file (PNG, TIFF, BMP, JPEG): a folder, or a list of files
    (from a glob pattern), in natural order.

    When every file name carries a number in the same pattern (``frame_000.png``,
    ``frame_001.png``...), those numbers are the frame numbers
    (:attr:`Movie.frame_numbers`): a dropped file is a missing frame, and every later
    frame keeps its time. Otherwise the frames are numbered in name order.
    """

    def __init__(
        self, path: str, *, files: list[str] | None = None, channel: int | None = None
    ) -> None:
        self.path = path
        self._channel = channel
        if files is None:
            names = [
                name
                for name in os.listdir(path)
                if Path(name).suffix.lower() in FRAME_SUFFIXES and not name.startswith(".")
            ]
            files = [os.path.join(path, name) for name in sorted(names, key=natural_key)]
        else:
            files = [f for f in files if Path(f).suffix.lower() in FRAME_SUFFIXES]
            if not files:
                raise InputError(
                    f"{path}: the pattern matches no frame file {list(FRAME_SUFFIXES)}"
                )
        suffixes = {
            Path(name).suffix.lower().replace(".tiff", ".tif").replace(".jpeg", ".jpg")
            for name in files
        }
        if len(suffixes) > 1:
            raise InputError(f"{path}: folder mixes frame formats {sorted(suffixes)}; keep one")
        if not files:
            others = sorted(os.listdir(path))[:3] if os.path.isdir(path) else []
            seen = f" (it holds {others}...)" if others else ""
            raise InputError(
                f"{path}: the movie has no frames: no {'/'.join(FRAME_SUFFIXES)} files{seen}"
            )
        self.files = files
        self.n_frames = _check_length(path, len(self.files))
        self.frame_numbers = _file_numbers(path, self.files)
        first = self._load(0)
        self.shape = first.shape  # type: ignore[assignment]
        self.dtype = _check_dtype(self.files[0], first.dtype)

    @property
    def spec(self) -> dict[str, Any]:
        return {"path": self.path, "channel": self._channel}  # a pattern is globbed again

    def _load(self, index: int) -> np.ndarray:
        name = self.files[index]
        frame = decode_picture(name, what="image", label=f"{name} (frame {index})")
        return to_grey(frame, name=f"{name} (frame {index})", channel=self._channel)

    def _read(self, index: int) -> np.ndarray:
        frame = self._load(index)
        if frame.shape != self.shape or frame.dtype != self.dtype:
            first = self._first_mismatch(index)
            raise InputError(
                f"{self.files[first]} (frame {first}): shape {frame.shape} {frame.dtype}, "
                f"but frame 0 is {self.shape} {self.dtype}; every frame must have one size"
            )
        return frame

    def _first_mismatch(self, index: int) -> int:
        """The first frame, up to ``index``, whose size differs from frame 0's (headers)."""
        from rollers.tracking.picture import picture_shape

        for k in range(1, index):
            try:
                if tuple(picture_shape(self.files[k]))[:2] != tuple(self.shape):
                    return k
            except InputError:
                return k
        return index


def _file_numbers(path: str, files: list[str]) -> np.ndarray | None:
    """Frame numbers from the file names when they all follow one pattern, else None."""
    pattern = re.compile(r"^(.*?)(\d+)(\D*)$")
    parts = [pattern.match(Path(f).name) for f in files]
    if not all(parts):
        return None
    stems = {(m.group(1), m.group(3)) for m in parts}  # type: ignore[union-attr]
    if len(stems) != 1:
        return None
    numbers = np.array([int(m.group(2)) for m in parts], dtype=np.int64)  # type: ignore[union-attr]
    duplicate = np.flatnonzero(np.diff(numbers) == 0)
    if len(duplicate):
        k = int(duplicate[0])
        raise InputError(
            f"{path}: {Path(files[k]).name} and {Path(files[k + 1]).name} both name frame "
            f"{numbers[k]}; keep one"
        )
    return numbers


class VideoMovie(Movie):
    """An AVI/MP4 (any format OpenCV's FFmpeg backend reads), as 8-bit frames.

    Colour frames become luma, or their ``channel`` (0 red, 1 green, 2 blue). Sequential
    reading decodes each frame once; reading by index seeks first (slower). The frame
    count comes from the container and is checked when reading: a file that ends early
    raises an error naming the first missing frame. The container's frame rate is not
    taken as the camera's (videos are often re-encoded at another rate).
    """

    def __init__(self, path: str, *, channel: int | None = None) -> None:
        import cv2

        if channel is not None and channel > 2:
            raise InputError(f"{path}: --channel {channel}: a video has channels 0-2 (R, G, B)")
        self.path = path
        self._channel = channel
        self._capture = cv2.VideoCapture(path)
        if not self._capture.isOpened():
            raise InputError(f"{path}: OpenCV cannot open this video")
        self.n_frames = _check_length(path, int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT)))
        ok, frame = self._capture.read()
        if not ok or frame is None:
            raise InputError(f"{path} frame 0: cannot decode the frame (corrupt or empty video)")
        self._next = 1
        self._last = self._grey(frame)
        self.shape = self._last.shape  # type: ignore[assignment]
        self.dtype = np.dtype(np.uint8)

    @property
    def spec(self) -> dict[str, Any]:
        return {"path": self.path, "channel": self._channel}

    def _grey(self, frame: np.ndarray) -> np.ndarray:
        import cv2

        if frame.ndim == 3:
            if self._channel is not None:
                return np.ascontiguousarray(frame[..., 2 - self._channel])  # BGR order
            return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        return frame

    def _read(self, index: int) -> np.ndarray:
        import cv2

        if index == self._next - 1 and self._last is not None:
            return self._last.copy()
        if index != self._next:
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, frame = self._capture.read()
        if not ok or frame is None:
            raise InputError(
                f"{self.path} frame {index}: cannot decode the frame (file truncated or corrupt; "
                f"the container announces {self.n_frames} frames)"
            )
        self._next = index + 1
        self._last = self._grey(frame)
        return self._last.copy()

    def close(self) -> None:
        self._capture.release()
