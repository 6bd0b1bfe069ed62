"""``rollers lattice``: picture (or movie) of the posts -> lattice file, overlay and densities."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rollers.core import InputError, atomic_outputs, check_output_path, check_positive
from rollers.core.jsonio import dumps_json

EXIT_NO_POSTS = 3  # the picture was read and segmented, and holds no post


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
            "and from the covered area, side by side, with a self-check that says in words "
            "when they disagree and which to trust. Exit status 0: posts found; 2: bad "
            f"input; {EXIT_NO_POSTS}: the picture holds no posts (said why; nothing written)."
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
    from rollers.pipeline.stages import read_post_image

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
    image = read_post_image(args.image, background=args.background, max_frames=args.max_frames)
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
    if result.lattice.n == 0:
        # an empty lattice is an answer, not an error, but never a silent one
        print(
            f"rollers lattice: error: no posts found in {args.image}: "
            f"{result.info.get('empty_reason', 'no post fitted')}; nothing written "
            f"(exit status {EXIT_NO_POSTS}). Check --polarity and --post-radius-um, or the "
            "picture itself.",
            file=sys.stderr,
        )
        return EXIT_NO_POSTS
    # The lattice and its overlay appear together or not at all.
    with atomic_outputs(output, overlay) as (lattice_tmp, overlay_tmp):
        save_lattice(result.lattice, lattice_tmp)
        plot_overlay(image, result, overlay_tmp)
    numbers = {**result.summary(), "lattice": str(output), "overlay": str(overlay)}
    if args.json:
        print(dumps_json(numbers))
    else:
        _print_numbers(numbers)
    return 0


def _print_numbers(numbers: dict) -> None:
    from rollers.lattice.segmentation.hidden import COUNT_VISIBLE_EDGE

    b_text = f"{numbers['b_um']:.3f} um"
    if numbers["b_estimated"]:
        b_text += f" (fitted, spread {numbers['b_spread_um']:.3f} um)"
    print(f"posts:            {numbers['n_posts']} ({numbers['n_edge']} cut by the border)")
    print(f"post radius b:    {b_text}")
    print(f"rho:              {numbers['rho_per_um2']:.6g} per um^2")
    print(f"rho pi b^2:       {numbers['rho_pi_b2_count']:.4f} from the count")
    print(
        f"                  {numbers['rho_pi_b2_count_corrected']:.4f} from the count corrected "
        f"for hidden posts (the posts showing >= {100 * COUNT_VISIBLE_EDGE:.0f}% of their edge, "
        f"{100 * numbers['hidden_fraction']:.1f}% of Poisson posts assumed uncounted)"
    )
    print(
        f"                  {numbers['rho_pi_b2_covered']:.4f} from -ln(1 - covered), "
        f"covered fraction {numbers['covered_fraction']:.4f}"
    )
    if numbers.get("density_check"):
        flag = "" if numbers["densities_agree"] else "WARNING: "
        print(f"self-check:       {flag}{numbers['density_check']}")
    print(f"lattice:          {numbers['lattice']}")
    print(f"overlay:          {numbers['overlay']}")
