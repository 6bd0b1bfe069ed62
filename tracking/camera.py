"""Camera and microscope files through their optional readers.

============  ===========================  =====================================
file          reader                       install
============  ===========================  =====================================
``.cine``     pims.CineSequence (Phantom)  ``pip install 'rollers[camera]'``
``.seq``      pims.NorpixSeq (Norpix)      ``pip install 'rollers[camera]'``
``.nd2``      nd2.ND2File (Nikon)          ``pip install 'rollers[nd2]'``
``.czi``      czifile.CziFile (Zeiss)      ``pip install 'rollers[czi]'``
============  ===========================  =====================================

Each reader is wrapped as a :class:`tracking.io.Movie` (frames streamed one at a time
for cine, seq and ND2; the frame rate the file records becomes
:attr:`Movie.frame_interval_s`, the ND2 voxel size :attr:`Movie.pixel_size_um`). A
missing reader is a one-line error naming the extra to install. No installed library
writes these formats, so the tests exercise the error paths and the adapters on stand-in
readers, not real camera files.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import numpy as np
from rollers.tracking.frames import Movie, _check_dtype, _check_length, _choose
from rollers.tracking.picture import to_grey

from rollers.core import InputError

#: suffix -> (module, extra, what)
READERS = {
    ".cine": ("pims", "camera", "Phantom .cine"),
    ".seq": ("pims", "camera", "Norpix .seq"),
    ".nd2": ("nd2", "nd2", "Nikon .nd2"),
    ".czi": ("czifile", "czi", "Zeiss .czi"),
}


def open_camera_file(path: str, *, channel: int | None = None, z: int | None = None) -> Movie:
    """Open a ``.cine``, ``.seq``, ``.nd2`` or ``.czi`` file (see the module table)."""
    suffix = Path(path).suffix.lower()
    module_name, extra, what = READERS[suffix]
    module = _import(module_name, extra, what)
    if suffix in (".cine", ".seq"):
        return PimsMovie(path, module, channel=channel)
    if suffix == ".nd2":
        return ND2Movie(path, module, channel=channel, z=z)
    return CZIMovie(path, module, channel=channel, z=z)


def _import(module_name: str, extra: str, what: str):
    try:
        return importlib.import_module(module_name)
    except ImportError:
        raise InputError(
            f"reading {what} files needs the {module_name} package: pip install 'rollers[{extra}]'"
        ) from None


class PimsMovie(Movie):
    """A Phantom ``.cine`` or Norpix ``.seq`` file through pims (frames read on demand)."""

    def __init__(self, path: str, pims: Any, *, channel: int | None = None) -> None:
        self.path = path
        self._channel = channel
        try:
            self._reader = pims.open(path)
        except Exception as error:  # pims raises many types on a damaged file
            raise InputError(f"{path}: pims cannot read this file ({error})") from None
        self.n_frames = _check_length(path, len(self._reader))
        first = self._read(0)
        self.shape = tuple(int(v) for v in first.shape)  # type: ignore[assignment]
        self.dtype = _check_dtype(path, first.dtype)
        rate = getattr(self._reader, "frame_rate", None)
        if isinstance(rate, int | float) and rate > 0:
            self.frame_interval_s = 1.0 / float(rate)

    @property
    def spec(self) -> dict[str, Any]:
        return {"path": self.path, "channel": self._channel}

    def _read(self, index: int) -> np.ndarray:
        name = f"{self.path} frame {index}"
        try:
            frame = np.asarray(self._reader[index])
        except Exception as error:
            raise InputError(f"{name}: cannot read the frame ({error})") from None
        return to_grey(frame, name=name, channel=self._channel)

    def close(self) -> None:
        close = getattr(self._reader, "close", None)
        if close is not None:
            close()


class _AxesMovie(Movie):
    """A lazily indexed array with named axes (T, C, Z, Y, X...) from a microscope file."""

    def _layout(self, array: Any, axes: str, channel: int | None, z: int | None) -> None:
        sizes = dict(zip(axes, array.shape, strict=True))
        index: list[Any] = []
        for axis in axes:
            size = int(sizes[axis])
            if axis == "T":
                index.append(slice(None))
            elif axis in "YX":
                index.append(slice(None))
            elif axis == "C":
                index.append(_choose(self.path, "channel", "--channel", channel, size, axes))
            elif axis == "Z":
                index.append(_choose(self.path, "Z plane", "--z", z, size, axes))
            elif size == 1:
                index.append(0)
            else:
                raise InputError(f"{self.path}: axis {axis!r} of size {size} is not supported")
        if "T" not in sizes:
            raise InputError(f"{self.path}: no time axis (axes {axes}): not a movie")
        self._array = array[tuple(index)]
        self.n_frames = _check_length(self.path, int(sizes["T"]))
        self.shape = (int(sizes["Y"]), int(sizes["X"]))
        self.dtype = _check_dtype(self.path, array.dtype)

    def _read(self, index: int) -> np.ndarray:
        try:
            return np.asarray(self._array[index])
        except Exception as error:
            raise InputError(
                f"{self.path} frame {index}: cannot read the frame ({error})"
            ) from None


class ND2Movie(_AxesMovie):
    """A Nikon ``.nd2`` file through the nd2 package (dask-backed, frames on demand)."""

    def __init__(
        self, path: str, nd2: Any, *, channel: int | None = None, z: int | None = None
    ) -> None:
        self.path = path
        self._channel, self._z = channel, z
        try:
            self._file = nd2.ND2File(path)
            array = self._file.to_dask()
            axes = "".join(self._file.sizes)
        except Exception as error:
            raise InputError(f"{path}: nd2 cannot read this file ({error})") from None
        self._layout(array, axes, channel, z)
        try:
            size = float(self._file.voxel_size().x)
            self.pixel_size_um = size if size > 0 else None
        except Exception:  # files without calibration
            self.pixel_size_um = None

    @property
    def spec(self) -> dict[str, Any]:
        return {"path": self.path, "channel": self._channel, "z": self._z}

    def close(self) -> None:
        self._file.close()


class CZIMovie(_AxesMovie):
    """A Zeiss ``.czi`` file through czifile (decoded into a memory map once)."""

    def __init__(
        self, path: str, czifile: Any, *, channel: int | None = None, z: int | None = None
    ) -> None:
        self.path = path
        self._channel, self._z = channel, z
        try:
            with czifile.CziFile(path) as czi:
                axes = czi.axes
                array = czi.asarray(out="memmap")
        except Exception as error:
            raise InputError(f"{path}: czifile cannot read this file ({error})") from None
        if axes.endswith("0") and array.shape[-1] == 1:  # czifile's trailing sample axis
            axes, array = axes[:-1], array[..., 0]
        self._layout(array, axes, channel, z)

    @property
    def spec(self) -> dict[str, Any]:
        return {"path": self.path, "channel": self._channel, "z": self._z}

    def _read(self, index: int) -> np.ndarray:
        return to_grey(super()._read(index), name=f"{self.path} frame {index}")
