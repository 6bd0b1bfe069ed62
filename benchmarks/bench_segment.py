"""Benchmark of post segmentation (issue 16): seconds per picture, ours vs a reference commit.

Renders the synthetic bright-field post pictures of the tests (b = 10 um at 1.15 um/px,
gradient 0.3, vignetting 0.1, SNR 20; ``rollers.simulate.post_image.poisson_post_picture``)
and times
``segment_posts`` with the given radius on the same pictures, side by side in one run, for

* *ours*: the working tree's ``rollers.lattice.segmentation``;
* *reference*: the code of ``--reference-commit`` (default 14002d7, the last commit before
  the namespace rename: its imports are ``lattice.segment`` and ``rollers_core``; a later
  commit is laid out as installed, ``rollers.lattice.segmentation``), extracted with
  ``git archive`` into a temporary folder and imported from there alone (checked).

Each side runs in its own subprocess with every engine held to one thread
(``NUMBA_NUM_THREADS``, ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` = 1,
``cv2.setNumThreads(1)``; scipy.fft runs on one worker by default); numba kernels are
compiled (or loaded from cache) on a 256^2 crop of the picture outside the timing. Each line
prints CPU seconds and wall seconds of both, the ratio of CPU seconds, and the number of
posts each found against the truth, so that a speed-up bought by finding fewer posts shows.

Run: ``.venv/bin/python benchmarks/bench_segment.py [--sizes 1024 2048]
[--densities 0.45 1.1] [--reference-commit 14002d7] [--no-reference] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ONE_THREAD = {
    "NUMBA_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}

# one timing, run in a subprocess: ``python -c WORKER import_name picture.npy pixel b``
WORKER = r"""
import json, sys, time
import numpy as np
try:
    import cv2
    cv2.setNumThreads(1)
except ImportError:
    pass
module, path, pixel, b = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
imported = __import__(module, fromlist=["segment_posts"])
segment_posts = imported.segment_posts
image = np.load(path)
segment_posts(image[:256, :256].copy(), pixel, b)  # warm-up: numba compile or cache load
cpu, wall = time.process_time(), time.perf_counter()
result = segment_posts(image, pixel, b, progress=False) if "rollers" in module else (
    segment_posts(image, pixel, b)
)
cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
print(json.dumps({"cpu": cpu, "wall": wall, "n": int(result.lattice.n),
                  "centres": np.asarray(result.centers_px).tolist(), "file": imported.__file__}))
"""


# the folders that ``pyproject.toml``'s package-dir installs as ``rollers.<name>``
NAMESPACE_FOLDERS = ("analysis", "lattice", "simulate", "tracking", "data")


def _extract(commit: str, folder: Path) -> tuple[Path, str]:
    """The code of ``commit`` under ``folder`` and the module to import from there.

    Before the namespace rename (14002d7 and older): the ``lattice`` and ``rollers_core``
    folders, module ``lattice.segment``. After it: the repository's top-level packages laid
    out as installed (``rollers/lattice`` for ``lattice``, ...), module
    ``rollers.lattice.segmentation``, so that a later commit can be timed against an earlier
    one in the same run."""
    names = subprocess.run(
        ["git", "ls-tree", "--name-only", commit],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    renamed = "rollers_core" not in names  # the rename moved it to rollers/core
    wanted = ["rollers", *NAMESPACE_FOLDERS] if renamed else ["lattice", "rollers_core"]
    archive = subprocess.run(
        ["git", "archive", "--format=tar", commit, *wanted],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    if not renamed:
        return folder, "lattice.segment"
    for name in NAMESPACE_FOLDERS:
        (folder / name).rename(folder / "rollers" / name)
    return folder, "rollers.lattice.segmentation"


def _time(module: str, picture: Path, python_path: str | None) -> dict:
    env = {**os.environ, **ONE_THREAD}
    if python_path is not None:
        env["PYTHONPATH"] = python_path
    done = subprocess.run(
        [sys.executable, "-c", WORKER, module, str(picture), "1.15", "10.0"],
        env=env,
        capture_output=True,
        text=True,
        cwd=python_path or ROOT,
    )
    if done.returncode != 0:
        raise SystemExit(f"{module} failed on {picture.name}:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Print seconds per picture, ours and the reference's, for every size and density."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[2048])
    parser.add_argument("--densities", type=float, nargs="+", default=[0.45, 1.1])
    parser.add_argument("--reference-commit", default="14002d7")
    parser.add_argument("--no-reference", action="store_true", help="time only our code")
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="time each picture this many times, the two sides alternating which goes first "
        "(the machine's speed drifts: the median ratio of the pairs is printed too)",
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1, got {args.repeat}")

    import numpy as np
    from rollers.simulate.post_image import poisson_post_picture as post_picture

    with tempfile.TemporaryDirectory() as folder:
        reference = None
        if not args.no_reference:
            path, module = _extract(args.reference_commit, Path(folder) / "reference")
            reference = (module, str(path))
        print(
            "size  rho pi b^2 | ours cpu s (wall) | reference cpu s (wall) | ratio | "
            "posts ours / reference / true (matched ours / reference) | threads 1 / 1",
            flush=True,
        )
        for size in args.sizes:
            for rho_pi_b2 in args.densities:
                picture = post_picture(rho_pi_b2, size, seed=int(100 * rho_pi_b2))
                path = Path(folder) / f"picture_{size}_{rho_pi_b2}.npy"
                np.save(path, picture.image)
                ratios = [
                    _pair(picture, path, size, rho_pi_b2, reference, reference_first=run % 2 == 1)
                    for run in range(args.repeat)
                ]
                if args.repeat > 1 and reference is not None:
                    median = float(np.median(ratios))
                    pairs = f"median ratio of {args.repeat} alternated pairs {median:5.2f}"
                    print(f"{size:5d} {rho_pi_b2:5.2f}      | {pairs}", flush=True)
    return 0


def _pair(picture, path: Path, size: int, rho_pi_b2: float, reference, reference_first: bool):
    """Time ours (and the reference, first when asked) on one picture; print the line and
    return the ratio of CPU seconds (None without a reference)."""
    import numpy as np
    from rollers.lattice.segmentation.evaluate import match_posts as match

    from rollers.core.reference import PIXEL_SIZE_UM as PIXEL_UM

    def reference_side() -> dict:
        old = _time(reference[0], path, reference[1])
        if not old["file"].startswith(reference[1]):
            raise SystemExit(f"the reference side imported {old['file']}, not {reference[1]}")
        return old

    old = reference_side() if reference is not None and reference_first else None
    ours = _time("rollers.lattice.segmentation", path, None)
    if reference is not None and old is None:
        old = reference_side()
    radius = 10.0 / PIXEL_UM
    n_true = int(picture.inside.sum())
    matched = len(match(picture.centers_px, np.array(ours["centres"]), radius / 2))
    line = f"{size:5d} {rho_pi_b2:5.2f}      | {ours['cpu']:7.1f} ({ours['wall']:6.1f}) "
    if old is None:
        print(f"{line}| - | - | {ours['n']} / - / {n_true} ({matched})", flush=True)
        return None
    old_matched = len(match(picture.centers_px, np.array(old["centres"]), radius / 2))
    print(
        f"{line}| {old['cpu']:7.1f} ({old['wall']:6.1f}) | "
        f"{old['cpu'] / ours['cpu']:5.2f} | {ours['n']} / {old['n']} / {n_true} "
        f"({matched} / {old_matched})",
        flush=True,
    )
    return old["cpu"] / ours["cpu"]


if __name__ == "__main__":
    raise SystemExit(main())
