"""The movie interface every reader of :mod:`tracking.io` and :mod:`tracking.camera`
implements (:class:`Movie`), and the checks they share."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from rollers.core import InputError


class Movie:
    """A sequence of 2-D frames of one shape and dtype (base class of the readers).

    Attributes
    ----------
    path : str
        The file or folder read (``"<array>"`` and the like for in-memory movies).
    n_frames : int
        Number of frames (>= 2).
    shape : (height, width)
        Shape of every frame.
    dtype : numpy.dtype
        Pixel type of the frames returned.
    pixel_size_um : float or None
        um per px when the file says it (OME-TIFF, ImageJ, camera metadata).
    frame_interval_s : float or None
        Time between frames when the file says it.
    frame_numbers : ndarray of int or None
        The frame number of each frame when the file names carry them (a folder
        ``frame_000.png ...``): a missing file is a missing frame, not a shift of all
        later ones. None: frame ``k`` is number ``k``.
    reopenable : bool
        Whether :attr:`spec` can reopen the movie in another process.
    """

    path: str
    n_frames: int
    shape: tuple[int, int]
    dtype: np.dtype
    pixel_size_um: float | None = None
    frame_interval_s: float | None = None
    frame_numbers: np.ndarray | None = None
    reopenable: bool = True

    def __len__(self) -> int:
        return self.n_frames

    def __getitem__(self, index: int) -> np.ndarray:
        index = int(index)
        if index < 0:
            index += self.n_frames
        if not 0 <= index < self.n_frames:
            raise IndexError(f"{self.path}: frame {index} out of range [0, {self.n_frames})")
        return self._checked(index)

    def __iter__(self) -> Iterator[np.ndarray]:
        return self.iter_frames()

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Yield frames ``start <= k < stop`` in order."""
        stop = self.n_frames if stop is None else min(int(stop), self.n_frames)
        for index in range(int(start), stop):
            yield self._checked(index)

    def number_of(self, index: int) -> int:
        """The frame number of frame ``index`` (its position unless the files say)."""
        return int(index) if self.frame_numbers is None else int(self.frame_numbers[index])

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

    def _checked(self, index: int) -> np.ndarray:
        frame = self._read(index)
        if frame.dtype.kind == "f":
            bad = ~np.isfinite(frame)
            if bad.any():
                row, column = (int(v[0]) for v in np.nonzero(bad))
                raise InputError(
                    f"{self.path} frame {index}: {int(bad.sum())} NaN or infinite pixel(s), "
                    f"first at row {row}, column {column}; detection needs finite pixels "
                    "(replace them, e.g. by the frame's median, before tracking)"
                )
        return frame

    def _read(self, index: int) -> np.ndarray:
        raise NotImplementedError

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({self.path!r}, n_frames={self.n_frames}, "
            f"shape={self.shape}, dtype={self.dtype})"
        )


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


def _choose(path: str, what: str, flag: str, value: int | None, size: int, axes: str) -> int:
    if value is None:
        if size == 1:
            return 0
        raise InputError(
            f"{path}: the movie has {size} {what}s (axes {axes}); choose one with {flag} "
            f"0..{size - 1}"
        )
    if not 0 <= value < size:
        raise InputError(f"{path}: {flag} {value} out of range: the movie has {size} {what}s")
    return int(value)
