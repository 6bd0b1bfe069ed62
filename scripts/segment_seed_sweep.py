"""Judge a change of the segmentation's path on more than one seed per case (issue 16).

The robustness grid (``tests/test_segment_robustness.py``) scores one picture per appearance
and density; its dense cases sit within one or two discs of the 0.99 precision target, so a
change that moves the decisions flips some of them either way by luck of the seed. This
script scores the installed ``rollers`` on the grid's 70 pictures and on further seed sets
of the dense cases, one JSON line per picture, and compares two such files: the grid cases
whose pass / short status changed, and per density the mean of each figure with the
standard error of the paired differences (the same pictures on both sides).

Session 7 judged the fast rounds' stop (5992ae0) and a looser stop of the exact stage's
deciding refits (not landed) this way, on 70 + 56 pictures (~15 min CPU per side).

Run, once per side (each side's own interpreter; a file already holding a case skips it)::

    .venv/bin/python scripts/segment_seed_sweep.py run before.jsonl --extra-seeds 3000 5000
    .venv/bin/python scripts/segment_seed_sweep.py run after.jsonl --extra-seeds 3000 5000
    .venv/bin/python scripts/segment_seed_sweep.py compare before.jsonl after.jsonl
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1] / "tests"
METRICS = ("precision", "recall_findable", "count_error", "area_error_vs_union", "rms_neighboured")
ABSOLUTE = ("count_error", "area_error_vs_union")  # compared by their size, not their sign


def _grid_module():
    """The grid's renderer, seeds and targets (the test renderer lives beside the tests: it
    must share no code with the fitter, so it is not part of the package)."""
    sys.path.insert(0, str(TESTS))
    import test_segment_robustness as grid

    return grid


def cases(
    grid, extra_seeds: list[int], densities: list[float], with_grid: bool = True
) -> Iterator[tuple[str, float, int]]:
    """``(appearance, rho_pi_b2, seed)``: the grid's own cases (seeds 1000 + ...), then each
    base of ``extra_seeds`` with the grid's offsets at ``densities``."""
    names, grid_densities = grid.GRID_APPEARANCES, grid.GRID_DENSITIES
    bases = ([1000] if with_grid else []) + list(extra_seeds)
    for base in bases:
        for rho in grid_densities if base == 1000 else densities:
            for name in names:
                yield name, rho, base + 10 * names.index(name) + grid_densities.index(rho)


def score_case(grid, name: str, rho_pi_b2: float, seed: int) -> dict:
    """Segment one picture of the grid's renderer and score it as the grid test does."""
    from rollers.lattice.segmentation import segment_posts

    truth = grid._picture(name, rho_pi_b2, grid.GRID_SIZE, seed)
    cpu = time.process_time()
    result = segment_posts(truth.image, grid.ip.PIXEL_UM, grid.ip.B_UM, progress=False)
    cpu = time.process_time() - cpu
    numbers = grid.ip.score(truth, result)
    try:
        grid._check(numbers, rho_pi_b2, "area_error_vs_union")
        passes = True
    except AssertionError:
        passes = False
    figures = {k: v for k, v in numbers.items() if isinstance(v, int | float)}
    return {"name": name, "rho": rho_pi_b2, "seed": seed, "pass": passes, "cpu": cpu, **figures}


def run(out: Path, extra_seeds: list[int], densities: list[float], with_grid: bool) -> None:
    """Append one JSON line per case not yet in ``out``."""
    for variable in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(variable, "1")
    grid = _grid_module()
    done = {_key(row) for row in _rows(out)} if out.exists() else set()
    for name, rho, seed in cases(grid, extra_seeds, densities, with_grid):
        if (name, rho, seed) in done:
            continue
        row = score_case(grid, name, rho, seed)
        with out.open("a") as handle:
            handle.write(json.dumps(row) + "\n")
        status = "pass" if row["pass"] else "short"
        print(f"{name} {rho} seed {seed}: {status}, precision {row['precision']:.4f}", flush=True)


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _key(row: dict) -> tuple[str, float, int]:
    return row["name"], row["rho"], row["seed"]


def paired_means(before: dict, after: dict, keys: list, metric: str) -> tuple[float, float, float]:
    """Mean of ``metric`` before and after over ``keys`` and the standard error of the mean
    paired difference (NaN with fewer than two pairs)."""
    a = np.array([before[k][metric] for k in keys], dtype=float)
    b = np.array([after[k][metric] for k in keys], dtype=float)
    if metric in ABSOLUTE:
        a, b = np.abs(a), np.abs(b)
    diff = b - a
    se = diff.std(ddof=1) / math.sqrt(len(diff)) if len(diff) > 1 else math.nan
    return float(a.mean()), float(b.mean()), float(se)


def compare(before_path: Path, after_path: Path) -> list[str]:
    """Lines of the comparison: grid status changes, then paired means per density."""
    before = {_key(r): r for r in _rows(before_path)}
    after = {_key(r): r for r in _rows(after_path)}
    shared = sorted(set(before) & set(after))
    grid_keys = [k for k in shared if k[2] < 2000]
    lines = [
        f"grid cases on both sides: {len(grid_keys)}; pass before "
        f"{sum(before[k]['pass'] for k in grid_keys)}, after "
        f"{sum(after[k]['pass'] for k in grid_keys)}"
    ]
    changed = [k for k in grid_keys if before[k]["pass"] != after[k]["pass"]]
    shortfalls = _grid_module().ip.shortfalls if changed else None
    for k in changed:
        was, now = before[k]["precision"], after[k]["precision"]
        change = "falls short" if before[k]["pass"] else "passes"
        # what the short side misses (the recall, say, while the precision stays)
        short = after[k] if before[k]["pass"] else before[k]
        missed = "; ".join(shortfalls(short, k[1]))
        lines.append(
            f"  {k[0]} {k[1]} (seed {k[2]}) {change} ({'after' if before[k]['pass'] else 'before'}"
            f": {missed}): precision {was:.4f} -> {now:.4f}"
        )
    for rho in sorted({k[1] for k in shared}):
        keys = [k for k in shared if k[1] == rho]
        if len(keys) < 2:
            continue
        lines.append(f"rho pi b^2 = {rho}: {len(keys)} pictures on both sides")
        for metric in METRICS:
            a, b, se = paired_means(before, after, keys, metric)
            label = f"|{metric}|" if metric in ABSOLUTE else metric
            lines.append(f"  {label:24s} {a:.4f} -> {b:.4f} ({b - a:+.4f} +- {se:.4f})")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run_parser = commands.add_parser("run", help="score the installed code, one line a case")
    run_parser.add_argument("out", type=Path)
    run_parser.add_argument("--extra-seeds", type=int, nargs="*", default=[3000, 5000])
    run_parser.add_argument("--densities", type=float, nargs="+", default=[0.75, 1.1])
    run_parser.add_argument("--no-grid", action="store_true", help="only the extra seeds")
    compare_parser = commands.add_parser("compare", help="compare two files of `run`")
    compare_parser.add_argument("before", type=Path)
    compare_parser.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.command == "run":
        run(args.out, args.extra_seeds, args.densities, not args.no_grid)
        return 0
    for path in (args.before, args.after):
        if not path.is_file():
            parser.error(f"no such file of `run`: {path}")
    print("\n".join(compare(args.before, args.after)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
