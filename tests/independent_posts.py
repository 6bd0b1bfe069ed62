"""Post pictures drawn by a model that is NOT the segmentation's, with their truth.

The segmentation fits a union of sharp discs blurred by a Gaussian (or a radial profile it
learns from the picture). Real pictures are not drawn that way: the optics, the resist
profile, the illumination and the camera all leave their mark. This renderer shares no
code with the fitter (``rollers.lattice.segmentation``) nor with
``rollers.simulate.post_image``: it builds the union of the posts on a fine grid, measures
the exact signed distance of every fine sample to the union's boundary (Euclidean distance
transforms), and draws the post from that distance through an edge function of its own
(error function or tanh, or two of them mixed: a rim with two blur widths), an interior
height per post (flat, domed, dark-centred; overlapping posts take the higher one, like the
resist of two overlapping posts), and a halo ring outside the union. Then pixel
integration, optional defocus (a pillbox), uneven illumination and vignetting, dust specks,
noise, 8-bit quantisation and JPEG compression. A temporal median of a roller movie with
faint posts is drawn too.

Helpers only (no tests here): ``APPEARANCES``, :func:`render`, :func:`render_movie_median`,
:func:`score`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy import ndimage, special
from scipy.spatial import cKDTree

PIXEL_UM = 1.15
B_UM = 10.0
R_PX = B_UM / PIXEL_UM


@dataclass(frozen=True)
class Appearance:
    """How a post picture looks (every length in pixels, amplitudes relative to the step
    between background and post)."""

    name: str
    bright_posts: bool = False  # fluorescence (True) or bright-field (dark posts)
    edge: str = "erf"  # "erf" (Gaussian-blurred step) or "tanh"
    edge_width: float = 1.0  # erf sigma, or the tanh scale
    second_width: float = 0.0  # a second, wider edge mixed in (two-blur rim)
    second_weight: float = 0.0
    halo: float = 0.0  # ring outside the union, amplitude
    halo_offset: float = 2.5
    halo_width: float = 1.2
    dome: float = 0.0  # interior height + dome * (1 - (d/R)^2)
    dark_centre: float = 0.0  # interior height - dark_centre * exp(-(d / 0.45 R)^2)
    defocus: float = 0.0  # pillbox radius
    gradient: float = 0.25  # linear illumination change across the picture
    gradient_angle: float = 35.0
    vignetting: float = 0.12  # relative drop at the corners
    dust_per_mpx: float = 0.0  # dust specks per million pixels
    contrast: float = 0.4  # post step relative to the background
    snr: float = 20.0  # post step over the noise sigma
    bits: int = 0  # 8: quantised to 8 bit
    jpeg_quality: int = 0  # > 0: JPEG-compressed (implies 8 bit)


APPEARANCES = {
    a.name: a
    for a in (
        Appearance("gaussian-blur"),
        Appearance("erf-wide", edge_width=1.7),
        Appearance("tanh-sharp", edge="tanh", edge_width=0.5),
        Appearance("tanh-wide", edge="tanh", edge_width=1.5, bright_posts=True),
        Appearance(
            "two-blur-rim",
            bright_posts=True,
            edge_width=0.7,
            second_width=2.6,
            second_weight=0.4,
        ),
        Appearance("halo", bright_posts=True, edge_width=0.9, halo=0.18),
        Appearance("domed", bright_posts=True, edge_width=0.9, dome=0.25),
        Appearance("dark-centre", bright_posts=True, edge_width=0.9, dark_centre=0.3),
        Appearance(
            "fluorescence-rim-halo-dome",
            bright_posts=True,
            edge_width=0.7,
            second_width=2.4,
            second_weight=0.35,
            halo=0.08,
            dome=0.12,
        ),
        Appearance("uneven-light", gradient=0.6, vignetting=0.35),
        Appearance("dust", dust_per_mpx=400.0),
        Appearance("defocus", edge_width=0.6, defocus=2.2),
        Appearance("jpeg-8bit", bits=8, jpeg_quality=80),
    )
}


@dataclass(frozen=True)
class Truth:
    """A rendered picture and what is known about it (the attributes the scoring reads)."""

    image: np.ndarray
    centers_px: np.ndarray
    radius_px: float
    inside: np.ndarray
    covered_fraction: float
    appearance: Appearance

    @property
    def rho_pi_b2_true(self) -> float:
        height, width = self.image.shape
        return float(self.inside.sum()) / (height * width) * math.pi * self.radius_px**2


def poisson_centres(rho_pi_b2: float, shape, radius: float, seed: int) -> np.ndarray:
    """Uniform random centres over the picture and a margin of one radius, in pixels."""
    rng = np.random.default_rng(seed)
    height, width = shape
    margin = radius + 2.0
    area = (width + 2 * margin) * (height + 2 * margin)
    n = rng.poisson(rho_pi_b2 / (math.pi * radius**2) * area)
    x = rng.uniform(-0.5 - margin, width - 0.5 + margin, n)
    y = rng.uniform(-0.5 - margin, height - 0.5 + margin, n)
    return np.column_stack([x, y])


def _fine_union(centres, radius, shape, fine, appearance):
    """The union on a grid ``fine`` times finer, and each fine sample's interior height
    (the highest of the posts covering it)."""
    height, width = shape
    fh, fw = height * fine, width * fine
    mask = np.zeros((fh, fw), bool)
    modulated = appearance.dome != 0 or appearance.dark_centre != 0
    level = np.full((fh, fw), -np.inf, np.float32) if modulated else None
    reach = math.ceil(radius * fine) + 2
    for x, y in centres:
        # fine sample (a, b) sits at x = (b + 0.5) / fine - 0.5 px
        cb, ca = (x + 0.5) * fine - 0.5, (y + 0.5) * fine - 0.5
        b0, b1 = max(0, int(cb) - reach), min(fw, int(cb) + reach + 1)
        a0, a1 = max(0, int(ca) - reach), min(fh, int(ca) + reach + 1)
        if b0 >= b1 or a0 >= a1:
            continue
        db = (np.arange(b0, b1) - cb) / fine
        da = (np.arange(a0, a1) - ca) / fine
        d = np.hypot(db[None, :], da[:, None])
        inside = d < radius
        mask[a0:a1, b0:b1] |= inside
        if modulated:
            # the resist of overlapping posts: the higher of the two
            h = 1.0 + appearance.dome * (1 - (d / radius) ** 2)
            h -= appearance.dark_centre * np.exp(-((d / (0.45 * radius)) ** 2))
            box = level[a0:a1, b0:b1]
            box[inside] = np.maximum(box[inside], h[inside])
    if not modulated:
        return mask, 1.0
    level[~mask] = 1.0
    return mask, level


def _edge(distance, kind, width):
    if kind == "tanh":
        return 0.5 * (1.0 + np.tanh(distance / width))
    return 0.5 * (1.0 + special.erf(distance / (math.sqrt(2.0) * width)))


def post_brightness(centres, radius, shape, appearance: Appearance, fine: int = 3):
    """The post signal per pixel (0 free space, ~1 on posts, halo and interior included),
    and the exact covered fraction of the picture."""
    mask, level = _fine_union(centres, radius, shape, fine, appearance)
    inside = ndimage.distance_transform_edt(mask)
    outside = ndimage.distance_transform_edt(~mask)
    signed = np.where(mask, inside - 0.5, 0.5 - outside) / fine  # px, > 0 inside
    del inside, outside
    value = _edge(signed, appearance.edge, appearance.edge_width)
    if appearance.second_weight > 0:
        wide = _edge(signed, appearance.edge, appearance.second_width)
        value = (1 - appearance.second_weight) * value + appearance.second_weight * wide
    value = value * level
    if appearance.halo:
        ring = np.exp(-0.5 * ((-signed - appearance.halo_offset) / appearance.halo_width) ** 2)
        value = value + appearance.halo * ring * (signed < 0)
    height, width = shape
    pixels = value.reshape(height, fine, width, fine).mean(axis=(1, 3))
    return pixels, float(mask.mean())


def _illumination(shape, appearance: Appearance) -> np.ndarray:
    height, width = shape
    u = np.linspace(-1, 1, width)[None, :]
    v = np.linspace(-1, 1, height)[:, None]
    angle = math.radians(appearance.gradient_angle)
    ramp = 1.0 + 0.5 * appearance.gradient * (u * math.cos(angle) + v * math.sin(angle)) / 1.42
    return ramp * (1.0 - appearance.vignetting * (u**2 + v**2) / 2.0)


def _dust(shape, appearance: Appearance, rng) -> np.ndarray:
    """Multiplicative specks: small blobs, darker or brighter."""
    height, width = shape
    n = rng.poisson(appearance.dust_per_mpx * height * width / 1e6)
    field = np.zeros(shape)
    for _ in range(n):
        x, y = rng.uniform(0, width), rng.uniform(0, height)
        sigma = rng.uniform(0.6, 1.5)
        amplitude = rng.uniform(0.3, 0.8) * appearance.contrast * rng.choice([-1.0, 1.0])
        r = math.ceil(4 * sigma)
        j0, j1 = max(0, int(x) - r), min(width, int(x) + r + 1)
        i0, i1 = max(0, int(y) - r), min(height, int(y) + r + 1)
        jj, ii = np.meshgrid(np.arange(j0, j1), np.arange(i0, i1))
        field[i0:i1, j0:j1] += amplitude * np.exp(-0.5 * ((jj - x) ** 2 + (ii - y) ** 2) / sigma**2)
    return field


def _camera(signal, appearance: Appearance, rng, background: float = 120.0) -> np.ndarray:
    """Counts from the post signal: illumination, dust, noise, quantisation, JPEG."""
    sign = 1.0 if appearance.bright_posts else -1.0
    step = appearance.contrast * background
    clean = _illumination(signal.shape, appearance) * (background + sign * step * signal)
    if appearance.dust_per_mpx:
        clean = clean * (1.0 + _dust(signal.shape, appearance, rng))
    noisy = clean + rng.normal(0.0, step / appearance.snr, signal.shape) * np.sqrt(
        clean / background
    )
    if appearance.bits == 8 or appearance.jpeg_quality:
        noisy = np.clip(np.round(noisy), 0, 255).astype(np.uint8)
        if appearance.jpeg_quality:
            _, data = cv2.imencode(
                ".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, appearance.jpeg_quality]
            )
            noisy = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    return np.asarray(noisy, dtype=np.float64)


def render(
    appearance: Appearance | str, rho_pi_b2: float, size: int, seed: int, radius: float = R_PX
) -> Truth:
    """A ``size`` x ``size`` picture of Poisson posts of ``radius`` px at ``rho_pi_b2``."""
    if isinstance(appearance, str):
        appearance = APPEARANCES[appearance]
    shape = (size, size)
    centres = poisson_centres(rho_pi_b2, shape, radius, seed)
    fine = 3 if size <= 1024 else 2
    signal, covered = post_brightness(centres, radius, shape, appearance, fine)
    rng = np.random.default_rng(seed + 7919)
    if appearance.defocus:
        r = appearance.defocus
        half = math.ceil(r)
        yy, xx = np.mgrid[-half : half + 1, -half : half + 1]
        kernel = np.clip(r + 0.5 - np.hypot(xx, yy), 0.0, 1.0)
        signal = ndimage.convolve(signal, kernel / kernel.sum(), mode="nearest")
    image = _camera(signal, appearance, rng)
    return Truth(image, centres, radius, _inside(centres, shape), covered, appearance)


def _inside(centres, shape) -> np.ndarray:
    height, width = shape
    x, y = centres[:, 0], centres[:, 1]
    return (x >= -0.5) & (x < width - 0.5) & (y >= -0.5) & (y < height - 0.5)


MOVIE_POSTS = Appearance(
    "movie-median", bright_posts=True, edge="tanh", edge_width=1.1, contrast=0.12
)


def render_movie_median(
    rho_pi_b2: float,
    size: int,
    seed: int,
    n_frames: int = 41,
    n_rollers: int | None = None,
    posts: Appearance = MOVIE_POSTS,
) -> Truth:
    """The temporal median of a movie of bright rollers over faint, tanh-edged bright posts
    (Poisson noise: each frame shows the posts at an SNR of ~2.4; the median lifts it to ~12,
    and leaves faint traces of the rollers). ``posts``: their edge, width and contrast."""
    shape = (size, size)
    centres = poisson_centres(rho_pi_b2, shape, R_PX, seed)
    signal, covered = post_brightness(centres, R_PX, shape, posts)
    rng = np.random.default_rng(seed + 104729)
    n_rollers = n_rollers or max(4, size * size // 3000)
    position = rng.uniform(0, size, (n_rollers, 2))
    velocity = rng.normal(0, 2.5, (n_rollers, 2))
    background = 400.0
    illumination = _illumination(shape, posts)
    step = posts.contrast * background
    yy, xx = np.mgrid[0:size, 0:size]
    frames = []
    for _ in range(n_frames):
        rollers = np.zeros(shape)
        for x, y in position:
            j0, j1 = max(0, int(x) - 5), min(size, int(x) + 6)
            i0, i1 = max(0, int(y) - 5), min(size, int(y) + 6)
            if j0 < j1 and i0 < i1:
                d2 = (xx[i0:i1, j0:j1] - x) ** 2 + (yy[i0:i1, j0:j1] - y) ** 2
                rollers[i0:i1, j0:j1] += 2.0 * background * np.exp(-0.5 * d2 / 1.3**2)
        clean = illumination * (background + step * signal) + rollers
        frames.append(rng.poisson(clean).astype(np.float32))
        position = (position + velocity) % size
    image = np.median(np.stack(frames), axis=0).astype(np.float64)
    return Truth(image, centres, R_PX, _inside(centres, shape), covered, posts)


# ----------------------------------------------------------------------------- scoring


def match(truth: np.ndarray, found: np.ndarray, cutoff: float) -> np.ndarray:
    """One-to-one pairs (truth index, found index) closer than ``cutoff``, nearest first."""
    if len(truth) == 0 or len(found) == 0:
        return np.zeros((0, 2), dtype=int)
    table = cKDTree(truth).sparse_distance_matrix(cKDTree(found), cutoff, output_type="ndarray")
    used_truth, used_found, pairs = set(), set(), []
    for k in np.argsort(table["v"], kind="stable"):
        i, j = int(table["i"][k]), int(table["j"][k])
        if i not in used_truth and j not in used_found:
            used_truth.add(i)
            used_found.add(j)
            pairs.append((i, j))
    return np.array(pairs, dtype=int).reshape(-1, 2)


def _interior(centres, radius, shape) -> np.ndarray:
    height, width = shape
    x, y = centres[:, 0], centres[:, 1]
    return (
        (x - radius > -0.5)
        & (x + radius < width - 0.5)
        & (y - radius > -0.5)
        & (y + radius < height - 0.5)
    )


FINDABLE_EDGE = 0.03


def visible_edge(centres: np.ndarray, radius: float, n_angles: int = 720) -> np.ndarray:
    """Fraction of each disc's circle outside every other disc (written here, not taken
    from the segmentation's hidden-post module: the truth is scored independently)."""
    tree = cKDTree(centres)
    angles = np.linspace(0.0, 2 * math.pi, n_angles, endpoint=False)
    ring = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    visible = np.ones(len(centres))
    for k, centre in enumerate(centres):
        others = [j for j in tree.query_ball_point(centre, 2 * radius) if j != k]
        if others:
            points = centre + ring
            d = np.hypot(*(points[:, None, :] - centres[others][None, :, :]).transpose(2, 0, 1))
            visible[k] = float(np.mean((d >= radius).all(axis=1)))
    return visible


def score(truth: Truth, segmentation) -> dict:
    """Recall and precision over interior posts (matched one-to-one within b/2), centre RMS
    of isolated posts (no other within 2b + 2 px) and of posts with a neighbour within 2b,
    and the densities against the truth."""
    radius = truth.radius_px
    shape = truth.image.shape
    true_c, found_c = truth.centers_px, np.asarray(segmentation.centers_px).reshape(-1, 2)
    pairs = match(true_c, found_c, 0.5 * radius)
    true_interior = _interior(true_c, radius, shape)
    found_interior = _interior(found_c, radius, shape)
    matched_true = np.zeros(len(true_c), bool)
    matched_found = np.zeros(len(found_c), bool)
    matched_true[pairs[:, 0]] = True
    matched_found[pairs[:, 1]] = True
    nearest = cKDTree(true_c).query(true_c, k=2)[0][:, 1] if len(true_c) > 1 else np.full(1, np.inf)
    errors = found_c[pairs[:, 1]] - true_c[pairs[:, 0]]
    isolated = (nearest > 2 * radius + 2) & true_interior
    neighboured = (nearest < 2 * radius) & true_interior
    is_iso, is_nb = isolated[pairs[:, 0]], neighboured[pairs[:, 0]]

    def rms(which):
        return float(np.sqrt(np.mean(np.sum(errors[which] ** 2, 1)))) if which.any() else math.nan

    # posts showing at least 3% of their edge (an arc of 0.19 b): the others no picture
    # shows (Poisson geometry: 0.5% of the posts at rho pi b^2 = 0.45, 8% at 1.1)
    findable = true_interior & (visible_edge(true_c, radius) >= FINDABLE_EDGE)
    rho_true = truth.rho_pi_b2_true
    corrected = float(getattr(segmentation, "rho_pi_b2_corrected", math.nan))
    area = float(segmentation.rho_pi_b2_covered)
    return {
        "n_true": int(true_interior.sum()),
        "n_found": int(found_interior.sum()),
        "n_matched_true": int((matched_true & true_interior).sum()),
        "n_matched_found": int((matched_found & found_interior).sum()),
        "recall": float((matched_true & true_interior).sum() / max(true_interior.sum(), 1)),
        "precision": float((matched_found & found_interior).sum() / max(found_interior.sum(), 1)),
        "recall_findable": float((matched_true & findable).sum() / max(findable.sum(), 1)),
        "recall_ceiling": float(findable.sum() / max(true_interior.sum(), 1)),
        "n_isolated": int(is_iso.sum()),
        "n_neighboured": int(is_nb.sum()),
        "rms_isolated": rms(is_iso),
        "rms_neighboured": rms(is_nb),
        "rho_pi_b2_true": rho_true,
        "rho_pi_b2_count": float(segmentation.rho_pi_b2),
        "rho_pi_b2_corrected": corrected,
        "rho_pi_b2_covered": area,
        "rho_pi_b2_covered_true": -math.log1p(-truth.covered_fraction),
        "count_error": corrected / rho_true - 1 if rho_true else math.nan,
        "area_error": area / rho_true - 1 if rho_true else math.nan,
        "area_error_vs_union": area / -math.log1p(-truth.covered_fraction) - 1
        if truth.covered_fraction > 0
        else math.nan,
    }


def shortfalls(numbers: dict, rho_pi_b2: float, area_key: str = "area_error_vs_union") -> list:
    """The targets of issue 16 that ``numbers`` (of :func:`score`) miss, each named with
    its figure: precision >= 0.99; recall of the findable posts >= 0.99 up to
    rho pi b^2 = 0.45, >= 0.95 above; centre RMS <= 0.15 px for isolated posts (none: not
    judged) and <= 0.75 px with a neighbour within 2b; corrected count within 3 % and
    ``area_key`` within 2 % of the truth."""
    missed = []
    if not numbers["precision"] >= 0.99:
        missed.append(f"precision {numbers['precision']:.4f}")
    if not numbers["recall_findable"] >= (0.99 if rho_pi_b2 <= 0.45 else 0.95):
        missed.append(f"recall {numbers['recall_findable']:.4f}")
    if not (math.isnan(numbers["rms_isolated"]) or numbers["rms_isolated"] <= 0.15):
        missed.append(f"RMS isolated {numbers['rms_isolated']:.3f} px")
    if not numbers["rms_neighboured"] <= 0.75:
        missed.append(f"RMS with a neighbour {numbers['rms_neighboured']:.3f} px")
    if not abs(numbers["count_error"]) <= 0.03:
        missed.append(f"corrected count {100 * numbers['count_error']:+.1f}%")
    if not abs(numbers[area_key]) <= 0.02:
        missed.append(f"area {100 * numbers[area_key]:+.1f}%")
    return missed


def with_settings(appearance: Appearance | str, **changes) -> Appearance:
    """An appearance with other renderer settings (fresh pictures of the same kind)."""
    if isinstance(appearance, str):
        appearance = APPEARANCES[appearance]
    return replace(appearance, **changes)
