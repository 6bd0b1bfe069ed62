"""Still pictures: the one decoder of PNG, JPEG, BMP and TIFF images.

``rollers lattice`` (the picture of the posts), ``rollers run`` (an experiment's post
pictures) and the folder-of-frames movies all read a picture here, so that a file gives
the same array whichever command reads it: TIFF through tifffile (every bit depth,
first page), everything else through OpenCV with the bit depth kept; colour is turned into
grey with the luma weights of :func:`to_grey` (movie frames too).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from rollers.core import InputError

TIFF_SUFFIXES = (".tif", ".tiff")
#: Picture formats read by OpenCV (besides TIFF).
PICTURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
#: ITU-R BT.601 luma weights of R, G, B.
_LUMA = np.array([0.299, 0.587, 0.114])


def to_grey(frame: np.ndarray, *, name: str = "frame", channel: int | None = None) -> np.ndarray:
    """Return ``frame`` as a 2-D image, dtype kept: RGB(A) channel-last frames become their
    ``channel`` (0-based) or, without one, luma (0.299 R + 0.587 G + 0.114 B)."""
    if frame.ndim == 2:
        if channel not in (None, 0):
            raise InputError(f"{name}: channel {channel} asked of a single-channel frame")
        return frame
    if frame.ndim == 3 and frame.shape[-1] in (3, 4):
        if channel is not None:
            if channel >= frame.shape[-1]:
                raise InputError(
                    f"{name}: channel {channel} asked, the frames have {frame.shape[-1]} (0-based)"
                )
            return np.ascontiguousarray(frame[..., channel])
        grey = frame[..., :3].astype(np.float64) @ _LUMA
        if np.issubdtype(frame.dtype, np.integer):
            return np.rint(grey).astype(frame.dtype)
        return grey.astype(frame.dtype)
    raise InputError(f"{name}: expected a 2-D grey or RGB(A) frame, got shape {frame.shape}")


def decode_picture(
    path: str | os.PathLike[str], *, what: str = "picture", label: str | None = None
) -> np.ndarray:
    """The pixels of a picture file as stored: 2-D grey, or channel-last RGB(A).

    Parameters
    ----------
    path : path-like
        PNG, JPEG, BMP or TIFF (first page of a TIFF).
    what : str
        What the file is, for the error message ("post image", "image"...).
    label : str, optional
        How the message names the file (default: its path), e.g. ``"f02.png (frame 2)"``.

    Raises
    ------
    InputError
        If the file is missing or cannot be decoded.
    """
    name = os.fspath(path)
    label = name if label is None else label
    if not os.path.isfile(name):
        raise InputError(f"{label}: no such file")
    try:
        if name.lower().endswith(TIFF_SUFFIXES):
            import tifffile

            image = tifffile.imread(name, key=0)
        else:
            import cv2

            _check_complete(name, label, what)
            image = cv2.imread(name, cv2.IMREAD_UNCHANGED)
            if image is not None and image.ndim == 3:
                image = image[..., ::-1]  # OpenCV gives BGR(A); the luma weights want RGB(A)
    except Exception as error:  # decoders raise many types on a damaged file
        raise InputError(f"{label}: not a readable image ({what}: {error})") from None
    if image is None:
        raise InputError(f"{label}: not a readable image (the {what} is corrupt or no image)")
    return np.ascontiguousarray(image)


_PNG_END = b"IEND\xaeB`\x82"
_JPEG_END = b"\xff\xd9"


def _check_complete(name: str, label: str, what: str) -> None:
    """Refuse a PNG or JPEG cut short (a copy interrupted) before OpenCV sees it: libpng
    prints its own line on stderr and libjpeg decodes the missing part as grey."""
    suffix = Path(name).suffix.lower()
    if suffix not in (".png", ".jpg", ".jpeg"):
        return
    with open(name, "rb") as handle:
        handle.seek(max(0, os.path.getsize(name) - 64))
        tail = handle.read().rstrip(b"\0")
    end = _PNG_END if suffix == ".png" else _JPEG_END
    if not tail.endswith(end):
        raise InputError(f"{label}: not a readable image (the {what} is truncated)")


def read_picture(path: str | os.PathLike[str], *, what: str = "picture") -> np.ndarray:
    """A still picture as a 2-D float64 grey image (colour converted with luma weights)."""
    name = os.fspath(path)
    image = decode_picture(name, what=what)
    return np.asarray(to_grey(image, name=name), dtype=np.float64)


def picture_shape(path: str | os.PathLike[str], *, what: str = "picture") -> tuple[int, int]:
    """``(rows, columns)`` of a picture (a TIFF's header only; other formats decoded)."""
    name = os.fspath(path)
    if name.lower().endswith(TIFF_SUFFIXES) and os.path.isfile(name):
        import tifffile

        try:
            with tifffile.TiffFile(name) as tif:
                shape = tif.pages[0].shape
        except Exception as error:  # tifffile raises many types on a damaged file
            raise InputError(f"{name}: not a readable image ({what}: {error})") from None
        return int(shape[0]), int(shape[1])
    rows, columns = decode_picture(name, what=what).shape[:2]
    return int(rows), int(columns)


def is_still_picture(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is one picture (PNG/JPEG/BMP, or a TIFF holding a single frame),
    rather than a movie (a TIFF stack, a video, a folder of frames)."""
    name = os.fspath(path)
    suffix = Path(name).suffix.lower()
    if not os.path.isfile(name):
        return False
    if suffix in PICTURE_SUFFIXES:
        return True
    if suffix not in TIFF_SUFFIXES:
        return False
    import tifffile

    try:
        with tifffile.TiffFile(name) as tif:
            shape = tif.series[0].shape
            n_pages = len(tif.pages)
    except Exception as error:  # tifffile raises many types on a damaged file
        raise InputError(f"{name}: not a readable TIFF ({error})") from None
    grey = shape[:-1] if len(shape) >= 3 and shape[-1] in (3, 4) else shape
    return len(grey) <= 2 and n_pages <= 1
