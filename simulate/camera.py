"""The synthetic microscope: optics, camera noise and gain, and the movie writers.

:class:`Optics` says what the sample looks like (roller size and blur, brightness spread,
illumination, post contrast) and :class:`Camera` how it is recorded (bit depth,
signal-to-noise ratio, background and read noise, gain, bias, exposure and its
sub-frame samples). :func:`rollers.simulate.movie.render_movie` takes one of each. Here
also: the photon budget they imply, the drawing of blurred discs, the noise of an
exposure, and the writers that stream frames to a TIFF stack or a video file.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np

from rollers.core import InputError, atomic_output, check_positive
from rollers.core.reference import ROLLER_RADIUS_UM

#: Above this many bytes of pixel data a TIFF stack is written as BigTIFF (classic TIFF
#: offsets are 32-bit and stop at 4 GiB; keep a safety margin for the page headers).
BIGTIFF_BYTES = 2**31
MOVIE_SUFFIXES = (".tif", ".tiff", ".avi", ".mp4")


@dataclass(frozen=True)
class Optics:
    """What the sample looks like through the microscope.

    Attributes
    ----------
    roller_radius_um : float
        Roller radius ``a`` (2.4 um in the reference experiment, docs/design.md section 2).
    psf_sigma_px : float
        Width of the edge blur (optics) of each disc, in pixels.
    brightness_spread : float
        Standard deviation of the log of the per-roller brightness factor (median 1).
    illumination_gradient : float
        Relative change of illumination across the field (left to right and top to
        bottom, half each): the background and every signal are multiplied by it.
    post_contrast : float
        Post brightness above background as a fraction of the roller peak (negative: dark
        posts).
    """

    roller_radius_um: float = ROLLER_RADIUS_UM
    psf_sigma_px: float = 0.6
    brightness_spread: float = 0.15
    illumination_gradient: float = 0.2
    post_contrast: float = 0.1

    def __post_init__(self) -> None:
        check_positive("roller_radius_um", self.roller_radius_um)
        check_positive("psf_sigma_px", self.psf_sigma_px)
        check_positive("brightness_spread", self.brightness_spread, allow_zero=True)


@dataclass(frozen=True)
class Camera:
    """How the camera records: bit depth, noise, gain and exposure.

    Attributes
    ----------
    bit_depth : {8, 12, 16}
        8 writes ``uint8``, 12 and 16 write ``uint16``; video files are 8-bit whatever it is.
    snr : float
        Signal-to-noise ratio ``S / sqrt(B + sigma_r**2)``: ``S`` the peak photo-electron
        count above background of a roller of median brightness at rest, ``B`` the mean
        background photo-electrons per pixel, ``sigma_r`` the read noise in electrons
        (the denominator is the standard deviation of a background pixel).
    background_e, read_noise_e : float
        Mean background (e-/pixel) and Gaussian read noise (e- rms).
    gain_adu_per_e : float, optional
        Camera gain; by default 1 ADU/e-, reduced if needed so that the brightest
        expected pixel stays below 80% of full scale.
    offset_adu : float
        Camera bias added to every pixel.
    exposure : float
        Exposure as a fraction of the frame interval, in [0, 1]; 0 means no motion blur.
    n_subframes : int
        Sub-frame samples over the exposure (motion blur); 1 means no blur.
    """

    bit_depth: int = 16
    snr: float = 10.0
    background_e: float = 100.0
    read_noise_e: float = 5.0
    gain_adu_per_e: float | None = None
    offset_adu: float = 10.0
    exposure: float = 0.5
    n_subframes: int = 5

    def __post_init__(self) -> None:
        if self.bit_depth not in (8, 12, 16):
            raise InputError(f"bit_depth must be 8, 12 or 16, got {self.bit_depth!r}")
        if not 0.0 <= self.exposure <= 1.0:
            raise InputError(
                f"exposure must be a fraction of the frame interval in [0, 1], got {self.exposure}"
            )
        if int(self.n_subframes) < 1:
            raise InputError(f"n_subframes must be >= 1, got {self.n_subframes}")
        check_positive("snr", self.snr)
        check_positive("background_e", self.background_e)
        check_positive("read_noise_e", self.read_noise_e, allow_zero=True)
        if self.gain_adu_per_e is not None:
            check_positive("gain_adu_per_e", self.gain_adu_per_e)

    @property
    def peak_e(self) -> float:
        """Peak photo-electrons above background of a median roller at rest."""
        return self.snr * math.sqrt(self.background_e + self.read_noise_e**2)

    @property
    def full_scale(self) -> int:
        """Largest pixel value, ADU."""
        return 2**self.bit_depth - 1


def split_settings(
    camera: Camera | None, optics: Optics | None, settings: Mapping[str, Any]
) -> tuple[Camera, Optics]:
    """``camera`` and ``optics`` (defaults when None) with single fields overridden.

    Lets ``render_movie(..., snr=4, roller_radius_um=3)`` stand for
    ``render_movie(..., camera=Camera(snr=4), optics=Optics(roller_radius_um=3))``; a
    keyword that is a field of neither is an error naming both sets of fields.
    """
    camera = camera if camera is not None else Camera()
    optics = optics if optics is not None else Optics()
    camera_fields = {f.name for f in dataclasses.fields(Camera)}
    optics_fields = {f.name for f in dataclasses.fields(Optics)}
    unknown = set(settings) - camera_fields - optics_fields
    if unknown:
        raise TypeError(
            f"unknown setting(s) {sorted(unknown)}: Camera has {sorted(camera_fields)}, "
            f"Optics has {sorted(optics_fields)}"
        )
    camera = dataclasses.replace(
        camera, **{k: v for k, v in settings.items() if k in camera_fields}
    )
    optics = dataclasses.replace(
        optics, **{k: v for k, v in settings.items() if k in optics_fields}
    )
    return camera, optics


def gain_for(camera: Camera, optics: Optics, max_brightness: float) -> float:
    """The camera's gain, ADU per electron: given, or the largest up to 1 that keeps the
    brightest expected pixel (5 sigma of noise included) below 80% of full scale."""
    if camera.gain_adu_per_e is not None:
        return float(camera.gain_adu_per_e)
    brightest_e = (
        camera.background_e + camera.peak_e * (max_brightness + max(optics.post_contrast, 0.0))
    ) * (1 + abs(optics.illumination_gradient) / 2)
    brightest_e += 5 * math.sqrt(brightest_e + camera.read_noise_e**2)
    return check_positive(
        "gain_adu_per_e", min(1.0, 0.8 * (camera.full_scale - camera.offset_adu) / brightest_e)
    )


def illumination(height: int, width: int, gradient: float) -> np.ndarray:
    """Relative illumination: a linear ramp, ``1 +- gradient/2`` from corner to corner."""
    ramp_x = (np.arange(width) / max(width - 1, 1) - 0.5) * gradient / 2
    ramp_y = (np.arange(height) / max(height - 1, 1) - 0.5) * gradient / 2
    return (1.0 + ramp_y[:, None] + ramp_x[None, :]).astype(np.float64)


@numba.njit(cache=True)
def paint_discs(image, xs, ys, amps, radius, edge_sigma):  # pragma: no cover - numba
    """Add blurred discs ``amp * erfc((r - radius) / (sqrt(2) sigma)) / 2`` in place.

    Hand-written because only a small patch around each disc is touched: a full-frame
    Gaussian per roller would cost a frame's worth of work per roller.
    """
    height, width = image.shape
    half = radius + 4.0 * edge_sigma + 1.0
    scale = 1.0 / (math.sqrt(2.0) * edge_sigma)
    for n in range(xs.shape[0]):
        x0 = xs[n]
        y0 = ys[n]
        j0 = max(0, int(x0 - half))
        j1 = min(width - 1, int(x0 + half) + 1)
        i0 = max(0, int(y0 - half))
        i1 = min(height - 1, int(y0 + half) + 1)
        for i in range(i0, i1 + 1):
            dy = i - y0
            for j in range(j0, j1 + 1):
                dx = j - x0
                r = math.sqrt(dx * dx + dy * dy)
                image[i, j] += amps[n] * 0.5 * math.erfc((r - radius) * scale)


def expose(
    expected_e: np.ndarray, camera: Camera, gain: float, rng: np.random.Generator
) -> np.ndarray:
    """Shot noise (Poisson), read noise (Gaussian), gain, bias, quantisation and clipping."""
    electrons = rng.poisson(expected_e).astype(np.float64)
    if camera.read_noise_e > 0:
        electrons += rng.normal(0.0, camera.read_noise_e, electrons.shape)
    adu = np.rint(electrons * gain + camera.offset_adu)
    np.clip(adu, 0, camera.full_scale, out=adu)
    return adu.astype(np.uint8 if camera.bit_depth == 8 else np.uint16)


def write_frames(
    frames: Iterable[np.ndarray],
    path: str | Path,
    n_frames: int,
    shape: tuple[int, int],
    bit_depth: int,
    fps: float,
) -> None:
    """Stream ``frames`` to a TIFF stack (BigTIFF when large) or a video, atomically."""
    suffix = Path(path).suffix.lower()
    with atomic_output(path) as tmp:
        if suffix in (".tif", ".tiff"):
            import tifffile

            itemsize = 1 if bit_depth == 8 else 2
            bigtiff = n_frames * shape[0] * shape[1] * itemsize > BIGTIFF_BYTES
            with tifffile.TiffWriter(tmp, bigtiff=bigtiff) as writer:
                for frame in frames:
                    writer.write(frame, contiguous=True, photometric="minisblack")
        else:
            _write_video(frames, tmp, suffix, shape, bit_depth, fps)


def _write_video(frames, tmp: Path, suffix: str, shape, bit_depth: int, fps: float) -> None:
    import cv2

    if bit_depth != 8:
        warnings.warn(
            f"{suffix} videos are 8-bit: frames are scaled down from {bit_depth} bits", stacklevel=3
        )
    fourcc = cv2.VideoWriter_fourcc(*("MJPG" if suffix == ".avi" else "mp4v"))
    writer = cv2.VideoWriter(str(tmp), fourcc, float(fps), (shape[1], shape[0]), isColor=False)
    if not writer.isOpened():
        raise InputError(f"{tmp}: OpenCV cannot write {suffix} videos here")
    shift = bit_depth - 8
    try:
        for frame in frames:
            writer.write((frame >> shift).astype(np.uint8) if shift else frame)
    finally:
        writer.release()


__all__ = ["BIGTIFF_BYTES", "MOVIE_SUFFIXES", "Camera", "Optics"]
