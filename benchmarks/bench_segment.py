"""Benchmark of post segmentation (issue 5): seconds per picture, before vs after.

Renders the synthetic bright-field post pictures of the tests (b = 10 um at 1.15 um/px,
gradient 0.3, vignetting 0.1, SNR 20) at rho pi b^2 = 0.1, 0.45 and 1.1 and times
``lattice.segmentation.segment_posts`` with the given radius, side by side in one run, for

* *after*: the working tree's ``lattice.segmentation``;
* *before*: ``lattice/segment.py`` and the private modules of ``lattice/`` as they were
  at ``--reference-commit`` (read with ``git show``, imported as a private package from a
  temporary folder; its numba kernels are compiled once on a small warm-up picture, outside
  the timing, as are ours).

Each line prints the seconds of both, their ratio, and the number of posts each found
(against the truth), so that a speed-up bought by finding fewer posts would show.

Run: ``.venv/bin/python benchmarks/bench_segment.py [--sizes 512 2048]
[--densities 0.1 0.45 1.1] [--reference-commit 4f4ff92] [--no-reference]
[--exact-rounds 0]`` (``--exact-rounds 0``: the fast model only, see ``segment_posts``).
"""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_segment_truth import B_UM, PIXEL_UM, post_picture, score  # noqa: E402


def _reference_segment(commit: str, folder: Path):
    """``segment_posts`` of ``commit``, imported from ``folder/_segment_reference``.

    ``lattice/segment.py`` and every private module of ``lattice/`` at ``commit`` are
    copied, and their ``from lattice import _module`` imports made relative, so that the
    reference runs its own exact stage and hidden-post table, not the working tree's.
    """
    package = folder / "_segment_reference"
    package.mkdir()
    (package / "__init__.py").write_text("")
    listing = _git("ls-tree", "--name-only", f"{commit}:lattice/").split()
    private = [name[:-3] for name in listing if name.startswith("_") and name.endswith(".py")]
    private.remove("__init__")
    for name in ["segment", *private]:
        source = _git("show", f"{commit}:lattice/{name}.py")
        for module in private:
            source = source.replace(f"from lattice import {module} ", f"from . import {module} ")
        (package / f"{name}.py").write_text(source)
    sys.path.insert(0, str(folder))
    return importlib.import_module("_segment_reference.segment").segment_posts


def _git(*command: str) -> str:
    return subprocess.run(
        ["git", *command], cwd=ROOT, check=True, capture_output=True, text=True
    ).stdout


def _timed(segment, image, **kwargs) -> tuple[float, object]:
    start = time.perf_counter()
    result = segment(image, PIXEL_UM, B_UM, **kwargs)
    return time.perf_counter() - start, result


def main(argv: list[str] | None = None) -> int:
    """Print seconds per picture, before and after, for every size and density."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[512, 2048])
    parser.add_argument("--densities", type=float, nargs="+", default=[0.1, 0.45, 1.1])
    parser.add_argument("--reference-commit", default="4f4ff92")
    parser.add_argument("--no-reference", action="store_true", help="time only the new code")
    parser.add_argument(
        "--exact-rounds",
        type=int,
        default=None,
        help="exact_rounds of the new code (default: segment_posts' default)",
    )
    args = parser.parse_args(argv)

    from rollers.lattice.segmentation import segment_posts

    with tempfile.TemporaryDirectory() as folder:
        before = (
            None if args.no_reference else _reference_segment(args.reference_commit, Path(folder))
        )
        warm = post_picture(0.45, 96, seed=1).image
        segment_posts(warm, PIXEL_UM, B_UM, progress=False)
        if before is not None:
            before(warm, PIXEL_UM, B_UM)
        print(
            f"{'size':>5} {'rho pi b^2':>10} {'after s':>8} {'before s':>9} {'ratio':>6}"
            f"  found after / before / true"
        )
        for size in args.sizes:
            for rho_pi_b2 in args.densities:
                picture = post_picture(rho_pi_b2, size, seed=int(100 * rho_pi_b2))
                options = {"progress": False}
                if args.exact_rounds is not None:
                    options["exact_rounds"] = args.exact_rounds
                after_s, after = _timed(segment_posts, picture.image, **options)
                n_true = score(picture, after)["n_true"]
                if before is None:
                    print(
                        f"{size:>5} {rho_pi_b2:>10} {after_s:>8.1f} {'-':>9} {'-':>6}"
                        f"  {after.lattice.n} / - / {n_true}",
                        flush=True,
                    )
                    continue
                before_s, old = _timed(before, picture.image)
                print(
                    f"{size:>5} {rho_pi_b2:>10} {after_s:>8.1f} {before_s:>9.1f} "
                    f"{before_s / after_s:>6.2f}  {after.lattice.n} / {old.lattice.n} / "
                    f"{n_true}",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
