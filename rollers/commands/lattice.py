"""``rollers lattice``: picture (or movie) of the posts -> lattice file, overlay and densities."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

from rollers.core import InputError, atomic_outputs, check_output_path, check_positive

if TYPE_CHECKING:
    import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
TIFF_SUFFIXES = (".tif", ".tiff")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``lattice`` subcommand."""
    parser = subparsers.add_parser(
        "lattice",
        help="segment the post lattice from a picture or a movie",
        description=(
            "Find every post of a picture of the lattice (or of the temporal median of a "
            "movie, which removes the rollers), with sub-pixel centres, even where posts "
            "overlap; write the lattice (centres in um, post radius b, the window; edge "
            "posts flagged), an overlay PNG beside it, and print rho pi b^2 from the count "
            "and from the covered area, side by side."
        ),
    )
    parser.add_argument(
        "image", help="picture (PNG, JPEG, TIFF) or movie (TIFF stack, AVI/MP4, folder)"
    )
    parser.add_argument(
        "--pixel-size", type=float, required=True, metavar="UM", help="pixel size in um"
    )
    parser.add_argument(
        "--post-radius-um",
        type=float,
        default=None,
        metavar="UM",
        help="post radius b in um (10 in the reference experiment); fitted when omitted",
    )
    parser.add_argument(
        "-o", "--output", default="lattice.parquet", help="lattice file (.parquet or .json)"
    )
    parser.add_argument(
        "--overlay", default=None, help="overlay PNG (default: <output stem>_overlay.png)"
    )
    parser.add_argument(
        "--polarity",
        choices=("auto", "dark", "bright"),
        default="auto",
        help="posts darker (bright-field) or brighter (fluorescence) than the background",
    )
    parser.add_argument(
        "--background",
        choices=("median", "min"),
        default="median",
        help="for movies: temporal median (default) or minimum of the frames",
    )
    parser.add_argument(
        "--max-frames", type=int, default=51, help="for movies: frames used for the median"
    )
    parser.add_argument(
        "--interaction-range-um",
        type=float,
        default=None,
        metavar="UM",
        help="interaction range l stored in the lattice (default 2 b)",
    )
    parser.add_argument("--json", action="store_true", help="print the numbers as JSON")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Segment, write the lattice and the overlay, print the numbers."""
    from rollers.lattice.core import save_lattice
    from rollers.lattice.segmentation import plot_overlay, segment_posts

    pixel_size = check_positive("--pixel-size", args.pixel_size)
    for flag, value in (
        ("--post-radius-um", args.post_radius_um),
        ("--interaction-range-um", args.interaction_range_um),
    ):
        if value is not None:
            check_positive(flag, value)
    if args.max_frames < 1:
        raise InputError(f"--max-frames must be >= 1, got {args.max_frames}")
    output = Path(args.output)
    if output.suffix.lower() not in (".parquet", ".json"):
        raise InputError(f"{output}: the lattice file must end in .parquet or .json")
    overlay = Path(args.overlay) if args.overlay else output.with_name(output.stem + "_overlay.png")
    if overlay.suffix.lower() != ".png":
        raise InputError(f"--overlay {overlay}: the overlay is written as .png")
    if overlay.resolve() == output.resolve():
        raise InputError(f"--overlay {overlay}: the same path as the lattice file")
    check_output_path(output, what="-o")
    check_output_path(overlay, what="--overlay")
    image = read_post_image(args.image, args.background, args.max_frames)
    result = segment_posts(
        image,
        pixel_size,
        args.post_radius_um,
        polarity=args.polarity,
        interaction_range_um=args.interaction_range_um,
    )
    if image.max() == image.min():  # segment_posts answers "no posts"; here it is an error
        raise InputError(
            f"{args.image}: the picture is uniform (every pixel is {image.flat[0]:g}), no "
            "posts to find; is it the right file, or an all-black frame?"
        )
    # The lattice and its overlay appear together or not at all.
    with atomic_outputs(output, overlay) as (lattice_tmp, overlay_tmp):
        save_lattice(result.lattice, lattice_tmp)
        plot_overlay(image, result, overlay_tmp)
    numbers = {**result.summary(), "lattice": str(output), "overlay": str(overlay)}
    if args.json:
        print(json.dumps(numbers, default=_plain))
    else:
        _print_numbers(numbers)
    return 0


def read_post_image(path: str, background: str = "median", max_frames: int = 51) -> np.ndarray:
    """A 2-D picture of the posts from an image file, or the background of a movie.

    Still pictures (PNG/JPEG/BMP, a single-page TIFF) are read as they are; TIFF stacks,
    videos and folders of frames go through :func:`tracking.open_movie` and
    :func:`lattice.segmentation.background_from_frames` (median or minimum over time).
    """
    import numpy as np

    name = os.fspath(path)
    if not os.path.exists(name):
        raise InputError(f"{name}: no such file or folder")
    if os.path.isfile(name) and os.path.getsize(name) == 0:
        raise InputError(f"{name}: empty file")
    try:
        with _quiet_tifffile():
            image = _read_post_image(name, background, max_frames)
    except InputError:
        raise
    except (OSError, ValueError, IndexError, KeyError) as error:
        # tifffile and OpenCV raise these on truncated or damaged files
        raise InputError(f"{name}: truncated or damaged file ({error})") from None
    return np.asarray(image, dtype=np.float64)


def _read_post_image(name: str, background: str, max_frames: int) -> np.ndarray:
    from rollers.lattice.segmentation import background_from_frames

    suffix = Path(name).suffix.lower()
    if os.path.isfile(name) and suffix in IMAGE_SUFFIXES:
        return _read_still(name)
    if os.path.isfile(name) and suffix in TIFF_SUFFIXES:
        stack = _tiff_frames(name)
        if stack is None:
            return _read_still(name)
        return background_from_frames(stack, background, max_frames)
    try:
        from rollers.tracking import open_movie
    except ImportError as error:  # tracking is optional for this command
        raise InputError(f"{name}: cannot read movies without the tracking package") from error
    movie = open_movie(name)
    return background_from_frames(movie, background, max_frames)


@contextlib.contextmanager
def _quiet_tifffile():
    """Hold back tifffile's log lines on a damaged file: the error says it in one line."""
    logger = logging.getLogger("tifffile")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def _read_still(name: str) -> np.ndarray:
    import cv2
    import numpy as np

    image = cv2.imread(name, cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH)
    if image is None and name.lower().endswith(TIFF_SUFFIXES):
        image = _read_tiff_page(name)
    if image is None:
        raise InputError(f"{name}: not a readable image")
    if image.ndim == 3:
        image = cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2GRAY)
    return np.asarray(image, dtype=np.float64)


def _read_tiff_page(name: str) -> np.ndarray | None:
    import tifffile

    try:
        return tifffile.imread(name, key=0)
    except Exception:  # any decoding failure is an unreadable file
        return None


class _TiffPages:
    """Pages of a TIFF stack read one at a time (a sequence for background_from_frames)."""

    def __init__(self, name: str, count: int) -> None:
        self.name = name
        self.count = count

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, index: int) -> np.ndarray:
        import tifffile

        return tifffile.imread(self.name, key=int(index))


def _tiff_frames(name: str):
    """None for a single picture, else a lazily read sequence of frames."""
    import tifffile

    try:
        with tifffile.TiffFile(name) as tif:
            series = tif.series[0]
            shape = series.shape
            n_pages = len(series.pages) if hasattr(series, "pages") else len(tif.pages)
    except Exception as error:  # tifffile raises many kinds on a damaged file
        raise InputError(f"{name}: not a readable TIFF ({error})") from None
    grey_shape = shape[:-1] if shape[-1] in (3, 4) and len(shape) >= 3 else shape
    if len(grey_shape) <= 2:
        return None
    if n_pages >= 2:
        return _TiffPages(name, n_pages)
    with tifffile.TiffFile(name) as tif:  # one page holding a stack: small enough to read
        return list(tif.asarray().reshape(-1, *grey_shape[-2:]))


def _print_numbers(numbers: dict) -> None:
    b_text = f"{numbers['b_um']:.3f} um"
    if numbers["b_estimated"]:
        b_text += f" (fitted, spread {numbers['b_spread_um']:.3f} um)"
    print(f"posts:            {numbers['n_posts']} ({numbers['n_edge']} cut by the border)")
    print(f"post radius b:    {b_text}")
    print(f"rho:              {numbers['rho_per_um2']:.6g} per um^2")
    print(f"rho pi b^2:       {numbers['rho_pi_b2_count']:.4f} from the count")
    print(
        f"                  {numbers['rho_pi_b2_count_corrected']:.4f} from the count corrected "
        f"for hidden posts ({100 * numbers['hidden_fraction']:.1f}% assumed unseen)"
    )
    print(
        f"                  {numbers['rho_pi_b2_covered']:.4f} from -ln(1 - covered), "
        f"covered fraction {numbers['covered_fraction']:.4f}"
    )
    print(f"lattice:          {numbers['lattice']}")
    print(f"overlay:          {numbers['overlay']}")


def _plain(value):
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    raise TypeError(type(value).__name__)
