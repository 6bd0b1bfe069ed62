"""Movie readers: TIFF stacks, folders of PNG/TIFF frames, AVI/MP4 videos, in-memory arrays.

Every reader knows its frame count, frame shape and dtype before reading a pixel, returns
grey frames (colour is converted with the ITU-R 601 luma weights, as OpenCV does), streams
frames in order (``for frame in movie``) or by index (``movie[k]``), and names the file
and the frame when something is wrong. Readers are cheap to reopen, so that worker
processes open their own copy from :attr:`Movie.spec`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from rollers.tracking.picture import decode_picture, to_grey

from rollers.core import InputError

TIFF_SUFFIXES = (".tif", ".tiff")
VIDEO_SUFFIXES = (".avi", ".mp4", ".mov", ".mkv")
FRAME_SUFFIXES = (".png", ".tif", ".tiff")


class Movie:
    """A sequence of grey frames of one shape and dtype (base class of the readers).

    Attributes
    ----------
    path : str
        The file or folder read ("<array>" for in-memory movies).
    n_frames : int
        Number of frames (>= 2).
    shape : (height, width)
        Shape of every frame.
    dtype : numpy.dtype
        Pixel type of the frames returned.
    """

    path: str
    n_frames: int
    shape: tuple[int, int]
    dtype: np.dtype

    def __len__(self) -> int:
        return self.n_frames

    def __getitem__(self, index: int) -> np.ndarray:
        index = int(index)
        if index < 0:
            index += self.n_frames
        if not 0 <= index < self.n_frames:
            raise IndexError(f"{self.path}: frame {index} out of range [0, {self.n_frames})")
        return self._read(index)

    def __iter__(self) -> Iterator[np.ndarray]:
        return self.iter_frames()

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Yield frames ``start <= k < stop`` in order."""
        stop = self.n_frames if stop is None else min(int(stop), self.n_frames)
        for index in range(int(start), stop):
            yield self._read(index)

    @property
    def spec(self) -> dict[str, Any]:
        """What :func:`open_movie` needs to open the same movie again (in another process)."""
        return {"path": self.path}

    def close(self) -> None:
        """Release the file handles."""

    def __enter__(self) -> Movie:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read(self, index: int) -> np.ndarray:
        raise NotImplementedError

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({self.path!r}, n_frames={self.n_frames}, "
            f"shape={self.shape}, dtype={self.dtype})"
        )


def open_movie(path: str | os.PathLike[str] | np.ndarray) -> Movie:
    """Open a movie for reading, choosing the reader from what ``path`` is.

    Parameters
    ----------
    path : path-like or ndarray
        A TIFF stack (``.tif``/``.tiff``, multi-page or BigTIFF), a folder of PNG or TIFF
        frames (sorted naturally: ``f2`` before ``f10``), a video (``.avi``, ``.mp4``,
        ...) read through OpenCV, or an array of shape ``(n, height, width)``.

    Returns
    -------
    Movie
        With ``n_frames``, ``shape`` and ``dtype`` known.

    Raises
    ------
    InputError
        Missing or unreadable file, unknown format, fewer than two frames.
    """
    if isinstance(path, np.ndarray):
        return ArrayMovie(path)
    name = os.fspath(path)
    if not os.path.exists(name):
        raise InputError(f"{name}: no such file or folder")
    if os.path.isdir(name):
        return FolderMovie(name)
    suffix = Path(name).suffix.lower()
    if suffix in TIFF_SUFFIXES:
        return TiffMovie(name)
    if suffix in VIDEO_SUFFIXES:
        return VideoMovie(name)
    raise InputError(
        f"{name}: unknown movie format {suffix!r}; expected a TIFF stack "
        f"{list(TIFF_SUFFIXES)}, a video {list(VIDEO_SUFFIXES)} or a folder of frames"
    )


def natural_key(name: str) -> list[Any]:
    """Sort key that orders embedded numbers by value (``frame2`` before ``frame10``)."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def _check_length(path: str, n_frames: int) -> int:
    if n_frames == 0:
        raise InputError(f"{path}: the movie has no frames")
    if n_frames == 1:
        raise InputError(f"{path}: the movie has a single frame; tracking needs at least two")
    return n_frames


def _check_dtype(path: str, dtype: np.dtype) -> np.dtype:
    dtype = np.dtype(dtype)
    if dtype.kind not in "uif" or dtype.itemsize > 8 or dtype == np.bool_:
        raise InputError(f"{path}: pixel type {dtype} is not supported; expected integer or float")
    return dtype


class ArrayMovie(Movie):
    """An in-memory stack ``(n, height, width)`` or ``(n, height, width, 3|4)``."""

    def __init__(self, frames: np.ndarray) -> None:
        frames = np.asarray(frames)
        self.path = "<array>"
        if frames.ndim not in (3, 4):
            raise InputError(
                f"<array>: expected frames (n, height, width), got shape {frames.shape}"
            )
        self._frames = frames
        self.n_frames = _check_length(self.path, frames.shape[0])
        self.shape = tuple(int(v) for v in frames.shape[1:3])  # type: ignore[assignment]
        self.dtype = _check_dtype(self.path, frames.dtype)

    @property
    def spec(self) -> dict[str, Any]:
        raise InputError("an in-memory movie cannot be reopened in a worker process")

    def _read(self, index: int) -> np.ndarray:
        return to_grey(self._frames[index], name=f"<array> frame {index}")


class TiffMovie(Movie):
    """A multi-page TIFF or BigTIFF stack; direct reads when stored contiguously.

    Uncompressed contiguous stacks (what cameras and :func:`simulate.movie.render_movie`
    write) have every frame at a known offset: :meth:`as_memmap` gives the whole stack as a
    ``numpy.memmap``, and frames are read with one ``pread`` each (no tifffile overhead).
    Streaming deliberately does not go through the mapping: mapped pages stay resident
    and count towards the process memory, which would then grow with the movie length.
    Other stacks (compressed, tiled, scattered pages) are read page by page with tifffile.
    """

    def __init__(self, path: str) -> None:
        import tifffile

        self.path = path
        try:
            self._tiff = tifffile.TiffFile(path)
            series = self._tiff.series[0]
        except Exception as error:  # tifffile raises many types on corrupt files
            raise InputError(f"{path}: not a readable TIFF file ({error})") from None
        try:
            self._read_layout(series)
        except BaseException:
            self._tiff.close()  # a refused file is not left open
            raise

    def _read_layout(self, series: Any) -> None:
        path = self.path
        axes = series.axes
        shape = series.shape
        colour = axes.endswith("S") and shape[-1] in (3, 4)
        spatial = shape[:-1] if colour else shape
        self._page_mode = False
        if len(spatial) == 2:
            # One page per series (pages written separately): the pages are the frames.
            n_pages = len(self._tiff.pages)
            if n_pages > 1:
                self._page_mode = True
                spatial = (n_pages, *spatial)
            else:
                _check_length(path, 1)
        if len(spatial) < 2:
            raise InputError(f"{path}: TIFF holds no 2-D frames (shape {shape}, axes {axes})")
        self._frame_shape = tuple(shape) if self._page_mode else tuple(shape[len(spatial) - 2 :])
        self.n_frames = _check_length(path, int(np.prod(spatial[:-2])))
        self.shape = tuple(int(v) for v in spatial[-2:])  # type: ignore[assignment]
        self.dtype = _check_dtype(path, series.dtype)
        self._contiguous = None if self._page_mode else self._contiguous_layout(series)
        self._fd = os.open(path, os.O_RDONLY) if self._contiguous is not None else None

    def _contiguous_layout(self, series: Any) -> tuple[int, int, np.dtype] | None:
        """(offset, frame bytes, file dtype) of an uncompressed contiguous stack, else None."""
        offset = getattr(series, "dataoffset", None)
        if offset is None:
            return None
        dtype = np.dtype(self._tiff.byteorder + series.dtype.str[1:])
        frame_bytes = int(np.prod(self._frame_shape)) * dtype.itemsize
        if os.path.getsize(self.path) < offset + frame_bytes * self.n_frames:
            return None  # truncated: fall back to page reading, which names the frame
        return int(offset), frame_bytes, dtype

    def as_memmap(self) -> np.memmap:
        """The whole stack as a read-only ``numpy.memmap`` (contiguous stacks only)."""
        if self._contiguous is None:
            raise InputError(f"{self.path}: not stored contiguously; cannot memory-map it")
        offset, _, dtype = self._contiguous
        return np.memmap(
            self.path,
            dtype=dtype,
            mode="r",
            offset=offset,
            shape=(self.n_frames, *self._frame_shape),
        )

    def _read(self, index: int) -> np.ndarray:
        name = f"{self.path} frame {index}"
        if self._contiguous is not None:
            offset, frame_bytes, dtype = self._contiguous
            frame = np.empty(self._frame_shape, dtype)
            got = os.preadv(self._fd, [memoryview(frame).cast("B")], offset + index * frame_bytes)
            if got != frame_bytes:
                raise InputError(f"{name}: file ends inside the frame (truncated)")
        else:
            try:
                if self._page_mode:
                    frame = self._tiff.pages[index].asarray()
                else:
                    frame = self._tiff.series[0].asarray(key=index)
            except Exception as error:
                raise InputError(f"{name}: cannot read the frame ({error})") from None
            frame = np.asarray(frame)
            if frame.shape != self._frame_shape:
                raise InputError(
                    f"{name}: shape {frame.shape}, but the movie's frames are {self._frame_shape}"
                )
        if frame.dtype.byteorder not in ("=", "|"):
            frame = frame.astype(frame.dtype.newbyteorder("="))
        return to_grey(frame, name=name)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self._tiff.close()


class FolderMovie(Movie):
    """A folder of PNG or TIFF frames, one image per file, in natural order."""

    def __init__(self, path: str) -> None:
        self.path = path
        files = [
            name
            for name in os.listdir(path)
            if Path(name).suffix.lower() in FRAME_SUFFIXES and not name.startswith(".")
        ]
        suffixes = {Path(name).suffix.lower().replace(".tiff", ".tif") for name in files}
        if len(suffixes) > 1:
            raise InputError(f"{path}: folder mixes frame formats {sorted(suffixes)}; keep one")
        self.files = [os.path.join(path, name) for name in sorted(files, key=natural_key)]
        self.n_frames = _check_length(path, len(self.files))
        first = self._load(0)
        self.shape = first.shape  # type: ignore[assignment]
        self.dtype = _check_dtype(self.files[0], first.dtype)

    def _load(self, index: int) -> np.ndarray:
        name = self.files[index]
        frame = decode_picture(name, what="image", label=f"{name} (frame {index})")
        return to_grey(frame, name=f"{name} (frame {index})")

    def _read(self, index: int) -> np.ndarray:
        frame = self._load(index)
        if frame.shape != self.shape or frame.dtype != self.dtype:
            raise InputError(
                f"{self.files[index]} (frame {index}): shape {frame.shape} {frame.dtype}, "
                f"but frame 0 is {self.shape} {self.dtype}"
            )
        return frame


class VideoMovie(Movie):
    """An AVI/MP4 (any format OpenCV's FFmpeg backend reads), converted to 8-bit grey.

    Sequential reading decodes each frame once; reading by index seeks first (slower).
    The frame count comes from the container and is checked when reading: a file that
    ends early raises an error naming the first missing frame.
    """

    def __init__(self, path: str) -> None:
        import cv2

        self.path = path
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

    @staticmethod
    def _grey(frame: np.ndarray) -> np.ndarray:
        import cv2

        if frame.ndim == 3:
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
