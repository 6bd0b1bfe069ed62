"""Synthetic pictures of a post lattice, with ground truth, for testing segmentation.

A picture of the lithographed posts (docs/design.md section 2: b = 10 um at ~1.15 um/px, i.e. a
post ~17 px across) is rendered as the exact area coverage of each pixel by the union of
the (freely overlapping) discs, blurred by a Gaussian point-spread function, multiplied by
an uneven illumination and spoiled by Gaussian noise. The area coverage is sub-pixel
accurate (8 x 8 or 16 x 16 supersampling of the union inside every pixel that an edge
crosses), so that centre errors well below a pixel can be measured against the truth.

Pixel convention (shared with :mod:`lattice.segmentation` and trackpy): pixel ``(row i,
column j)`` is centred on ``x = j * pixel_size_um, y = i * pixel_size_um`` and covers
``[j - 1/2, j + 1/2) x [i - 1/2, i + 1/2)`` pixels; the image window is therefore
``(-p/2, (W - 1/2) p, -p/2, (H - 1/2) p)`` with ``p = pixel_size_um``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from rollers.lattice.core import Lattice
from scipy import ndimage

from rollers.core import InputError, check_positive
from rollers.core.reference import PIXEL_SIZE_UM, POST_RADIUS_UM

SeedLike = int | np.random.Generator | np.random.SeedSequence | None


@dataclass(frozen=True)
class PostImage:
    """A rendered post picture and what is known about it.

    Attributes
    ----------
    image : ndarray, shape (H, W), float64
        The picture, in camera counts.
    coverage : ndarray, shape (H, W), float64
        Exact fraction of each pixel covered by the union of posts (before blur and noise).
    centers_px : ndarray, shape (n, 2)
        ``(x, y)`` of every post that touches the picture, in pixels (convention above).
    radius_px : float
        Post radius in pixels.
    inside : ndarray of bool, shape (n,)
        True for posts whose centre lies inside the image window.
    window_um : (xmin, xmax, ymin, ymax)
        The image window in micrometres.
    params : dict
        Every rendering parameter (to redo it).
    """

    image: np.ndarray
    coverage: np.ndarray
    centers_px: np.ndarray
    radius_px: float
    inside: np.ndarray
    window_um: tuple[float, float, float, float]
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def covered_fraction(self) -> float:
        """Exact fraction of the picture covered by posts (the truth of segmentation)."""
        return float(self.coverage.mean())


def image_window_um(shape: tuple[int, int], pixel_size_um: float) -> tuple[float, ...]:
    """Window ``(xmin, xmax, ymin, ymax)`` in um of an image of ``shape = (H, W)``."""
    height, width = shape
    p = float(pixel_size_um)
    return (-0.5 * p, (width - 0.5) * p, -0.5 * p, (height - 0.5) * p)


@dataclass(frozen=True)
class PostStyle:
    """What a picture of the posts looks like: imaging mode, contrast, optics, noise.

    Attributes
    ----------
    mode : {"bright-field", "fluorescence"}
        Bright-field: posts darker than the background (they scatter light away);
        fluorescence: posts brighter (dyed resin, or a dye-filled post).
    background : float
        Mean background level in counts at the image centre.
    contrast : float
        Relative step between background and post level, in (0, 1].
    psf_sigma_px : float
        Standard deviation of the Gaussian point-spread function, in pixels (0: none).
    illumination_gradient : float
        Relative change of the illumination across the picture diagonal along
        ``gradient_angle_deg`` (0.3: from 0.85 to 1.15 of the mean).
    gradient_angle_deg : float
        Direction of the linear gradient.
    vignetting : float
        Relative drop of the illumination at the corners (quadratic).
    noise_sigma : float, optional
        Gaussian noise in counts. When None it follows from ``snr``.
    snr : float, optional
        Signal-to-noise ratio, the post-background step over the noise sigma (20 default).
        ``snr=None`` and ``noise_sigma=None`` give a noise-free picture.
    """

    mode: str = "bright-field"
    background: float = 1000.0
    contrast: float = 0.5
    psf_sigma_px: float = 1.0
    illumination_gradient: float = 0.3
    gradient_angle_deg: float = 30.0
    vignetting: float = 0.1
    noise_sigma: float | None = None
    snr: float | None = 20.0

    def __post_init__(self) -> None:
        if self.mode not in ("bright-field", "fluorescence"):
            raise InputError(f"mode must be 'bright-field' or 'fluorescence', got {self.mode!r}")
        if not 0 < self.contrast <= 1:
            raise InputError(f"contrast must be in (0, 1], got {self.contrast:g}")

    @property
    def noise(self) -> float:
        """The noise sigma in counts (0 for a noise-free picture)."""
        if self.noise_sigma is not None:
            return check_positive("noise sigma", self.noise_sigma, allow_zero=True)
        if self.snr is None:
            return 0.0
        return self.background * self.contrast / check_positive("snr", self.snr)


def render_post_image(
    lattice: Lattice | np.ndarray,
    shape: tuple[int, int],
    pixel_size_um: float,
    *,
    radius_um: float | None = None,
    style: PostStyle | None = None,
    supersample: int = 16,
    origin_um: tuple[float, float] = (0.0, 0.0),
    seed: SeedLike = None,
    **settings: Any,
) -> PostImage:
    """Render a picture of posts of radius ``b`` at the lattice centres.

    Parameters
    ----------
    lattice : Lattice or ndarray (n, 2)
        Post centres in um (a Lattice in another unit must be scaled first). Posts may
        overlap freely and may lie partly or wholly outside the picture.
    shape : (H, W)
        Picture size in pixels.
    pixel_size_um : float
        Side of a pixel in um, > 0.
    radius_um : float, optional
        Post radius b in um; default ``lattice.b``.
    style : PostStyle, optional
        Mode, contrast, blur, illumination and noise (default ``PostStyle()``).
    supersample : int
        Sub-samples per pixel side along edges: 8 or 16.
    origin_um : (x0, y0)
        Position in um of the centre of pixel (0, 0).
    seed : int or Generator, optional
        Seed of the noise.
    **settings
        Single fields of :class:`PostStyle` overriding ``style``, for short calls:
        ``render_post_image(centres, shape, 1.15, mode="fluorescence", snr=None)``.

    Returns
    -------
    PostImage
    """
    style = _style(style, settings)
    check_positive("pixel size", pixel_size_um)
    height, width = _shape_pair(shape)
    if supersample not in (8, 16):
        raise InputError(f"supersample must be 8 or 16, got {supersample}")
    centers_um, radius_um = _centres_and_radius(lattice, radius_um)
    radius_px = radius_um / pixel_size_um
    centers_px = (centers_um - np.asarray(origin_um, dtype=np.float64)) / pixel_size_um
    touching = _touching_image(centers_px, radius_px, height, width)
    centers_px = centers_px[touching]
    coverage = disc_union_coverage(centers_px, radius_px, (height, width), supersample)
    blurred = ndimage.gaussian_filter(coverage, style.psf_sigma_px, mode="nearest")
    sign = -1.0 if style.mode == "bright-field" else 1.0
    clean = style.background * (1.0 + sign * style.contrast * blurred)
    clean *= _illumination((height, width), style)
    sigma = style.noise
    rng = np.random.default_rng(seed)
    image = clean + (rng.normal(0.0, sigma, clean.shape) if sigma > 0 else 0.0)
    inside = _inside_window(centers_px, height, width)
    params = {
        "shape": [height, width],
        "pixel_size_um": float(pixel_size_um),
        "radius_um": float(radius_um),
        **dataclasses.asdict(style),
        "noise_sigma": sigma,
        "supersample": supersample,
        "origin_um": list(origin_um),
        "seed": seed if isinstance(seed, int | None) else repr(seed),
    }
    params.pop("snr")
    window = image_window_um((height, width), pixel_size_um)
    window = (
        window[0] + origin_um[0],
        window[1] + origin_um[0],
        window[2] + origin_um[1],
        window[3] + origin_um[1],
    )
    return PostImage(image, coverage, centers_px, radius_px, inside, window, params)


def _style(style: PostStyle | None, settings: dict[str, Any]) -> PostStyle:
    style = style if style is not None else PostStyle()
    names = {f.name for f in dataclasses.fields(PostStyle)}
    unknown = set(settings) - names
    if unknown:
        raise TypeError(f"unknown setting(s) {sorted(unknown)}: PostStyle has {sorted(names)}")
    return dataclasses.replace(style, **settings)


def poisson_post_picture(
    rho_pi_b2: float,
    size_px: int,
    seed: int,
    *,
    pixel_size_um: float = PIXEL_SIZE_UM,
    b_um: float = POST_RADIUS_UM,
    **settings: Any,
) -> PostImage:
    """A square picture of Poisson posts with its truth, for tests and benchmarks.

    Posts of radius ``b_um`` are drawn uniformly (overlapping freely) at density
    ``rho_pi_b2`` over the picture and a margin of one post, so that posts cut by the
    border exist too, and rendered by :func:`render_post_image` (``settings``: fields of
    :class:`PostStyle`; default bright-field, contrast 0.5, PSF 1 px, gradient 0.3,
    vignetting 0.1, SNR 20). The reference experiment's scale by default (docs/design.md
    section 2: b = 10 um at 1.15 um/px).
    """
    from rollers.lattice.generate import poisson_lattice

    margin = b_um + 2.0
    side = size_px * pixel_size_um + 2 * margin
    lattice = poisson_lattice(
        rho_pi_b2=rho_pi_b2, box=side, l=2 * b_um, b=b_um, seed=seed, length_unit="um"
    )
    centres = lattice.centers - margin
    return render_post_image(
        centres, (size_px, size_px), pixel_size_um, radius_um=b_um, seed=seed, **settings
    )


def disc_union_coverage(
    centers_px: np.ndarray, radius_px: float, shape: tuple[int, int], supersample: int = 16
) -> np.ndarray:
    """Fraction of each pixel covered by the union of discs of one radius.

    Pixels wholly inside a disc get 1, pixels an edge crosses get the fraction of their
    ``supersample**2`` sub-samples that fall in any disc. The union needs a per-pixel bit
    set (a sub-sample covered twice counts once), which no library offers: hence numba.

    Parameters
    ----------
    centers_px : ndarray (n, 2)
        Disc centres ``(x, y)`` in pixels (pixel ``(i, j)`` centred on ``(j, i)``).
    radius_px : float
        Disc radius in pixels.
    shape : (H, W)
    supersample : {8, 16}

    Returns
    -------
    ndarray (H, W) float64 in [0, 1]
    """
    height, width = _shape_pair(shape)
    words = supersample * supersample // 64
    bits = np.zeros((height, width, words), dtype=np.uint64)
    full = np.zeros((height, width), dtype=np.bool_)
    centres = np.ascontiguousarray(np.asarray(centers_px, dtype=np.float64).reshape(-1, 2))
    _stamp_discs(centres, float(radius_px), supersample, bits, full)
    return _coverage_from_bits(bits, full, supersample)


@numba.njit(cache=True)
def _stamp_discs(centres, radius, supersample, bits, full):  # pragma: no cover - numba
    height, width = full.shape
    half_diag = math.sqrt(0.5)
    step = 1.0 / supersample
    r2 = radius * radius
    for k in range(centres.shape[0]):
        cx = centres[k, 0]
        cy = centres[k, 1]
        j0 = max(0, math.floor(cx - radius - 1))
        j1 = min(width - 1, math.ceil(cx + radius + 1))
        i0 = max(0, math.floor(cy - radius - 1))
        i1 = min(height - 1, math.ceil(cy + radius + 1))
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                if full[i, j]:
                    continue
                dist = math.hypot(j - cx, i - cy)
                if dist + half_diag <= radius:
                    full[i, j] = True
                    continue
                if dist - half_diag >= radius:
                    continue
                for a in range(supersample):
                    y = i - 0.5 + (a + 0.5) * step - cy
                    for c in range(supersample):
                        x = j - 0.5 + (c + 0.5) * step - cx
                        if x * x + y * y < r2:
                            index = a * supersample + c
                            bits[i, j, index // 64] |= np.uint64(1) << np.uint64(index % 64)


@numba.njit(cache=True)
def _coverage_from_bits(bits, full, supersample):  # pragma: no cover - numba
    height, width, words = bits.shape
    out = np.zeros((height, width), dtype=np.float64)
    total = supersample * supersample
    for i in range(height):
        for j in range(width):
            if full[i, j]:
                out[i, j] = 1.0
                continue
            count = 0
            for w in range(words):
                value = bits[i, j, w]
                while value:
                    value &= value - np.uint64(1)
                    count += 1
            out[i, j] = count / total
    return out


def _shape_pair(shape: tuple[int, int]) -> tuple[int, int]:
    if len(shape) != 2 or int(shape[0]) < 1 or int(shape[1]) < 1:
        raise InputError(f"image shape must be (H, W) with H, W >= 1, got {shape!r}")
    return int(shape[0]), int(shape[1])


def _centres_and_radius(
    lattice: Lattice | np.ndarray, radius_um: float | None
) -> tuple[np.ndarray, float]:
    if isinstance(lattice, Lattice):
        if lattice.length_unit != "um":
            raise InputError(
                f"render_post_image needs a lattice in um, got {lattice.length_unit!r} "
                "(use Lattice.scaled)"
            )
        centres = lattice.centers
        radius = radius_um if radius_um is not None else lattice.b
    else:
        centres = np.asarray(lattice, dtype=np.float64).reshape(-1, 2)
        radius = radius_um
    if radius is None:
        raise InputError("post radius: give radius_um or a lattice with b")
    return centres, check_positive("post radius", radius)


def _touching_image(centres: np.ndarray, radius: float, height: int, width: int) -> np.ndarray:
    """True for discs that overlap the picture ``[-1/2, W - 1/2) x [-1/2, H - 1/2)``."""
    x, y = centres[:, 0], centres[:, 1]
    dx = np.maximum(np.maximum(-0.5 - x, x - (width - 0.5)), 0.0)
    dy = np.maximum(np.maximum(-0.5 - y, y - (height - 0.5)), 0.0)
    return dx * dx + dy * dy < radius * radius


def _inside_window(centres: np.ndarray, height: int, width: int) -> np.ndarray:
    x, y = centres[:, 0], centres[:, 1]
    return (x >= -0.5) & (x < width - 0.5) & (y >= -0.5) & (y < height - 0.5)


def _illumination(shape: tuple[int, int], style: PostStyle) -> np.ndarray:
    """Linear gradient times a quadratic fall-off: uneven microscope illumination."""
    height, width = shape
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    u = (xx - (width - 1) / 2) / max(width - 1, 1)
    v = (yy - (height - 1) / 2) / max(height - 1, 1)
    angle = math.radians(style.gradient_angle_deg)
    along = (u * math.cos(angle) + v * math.sin(angle)) / math.sqrt(2)
    gradient, vignetting = style.illumination_gradient, style.vignetting
    return (1.0 + gradient * along) * (1.0 - 2.0 * vignetting * (u * u + v * v))
