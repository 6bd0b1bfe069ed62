"""scripts/segment_seed_sweep.py: the multi-seed judge of segmentation path changes."""

import json
import math
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "segment_seed_sweep.py"


@pytest.fixture(scope="module")
def sweep(load_script):
    return load_script(SCRIPT)


def test_cases_are_the_grid_and_the_extra_seed_sets(sweep):
    grid = sweep._grid_module()
    cases = list(sweep.cases(grid, [3000, 5000], [0.75, 1.1]))
    assert len(cases) == 70 + 2 * 2 * len(grid.GRID_APPEARANCES)
    assert len({seed for _, _, seed in cases}) == len(cases)
    # the grid's own seeds, as test_robustness_grid draws them
    assert ("gaussian-blur", 1.1, 1004) in cases and ("movie-median", 0.1, 1130) in cases
    assert all(rho in (0.75, 1.1) for _, rho, seed in cases if seed >= 3000)


def _write(path, rows):
    path.write_text("".join(json.dumps(row) + "\n" for row in rows))


def _row(name, seed, passes, precision, count_error):
    figures = {"recall_findable": 0.97, "area_error_vs_union": 0.0, "rms_neighboured": 0.5,
               "rms_isolated": 0.05}  # fmt: skip
    return {"name": name, "rho": 1.1, "seed": seed, "pass": passes, "precision": precision,
            "count_error": count_error, **figures}  # fmt: skip


def test_compare_names_status_changes_and_pairs_the_differences(sweep, tmp_path):
    before, after = tmp_path / "before.jsonl", tmp_path / "after.jsonl"
    _write(before, [_row("a", 1004, True, 0.991, -0.02), _row("b", 3004, False, 0.980, 0.03)])
    _write(after, [_row("a", 1004, False, 0.989, 0.01), _row("b", 3004, False, 0.984, -0.05)])
    lines = sweep.compare(before, after)
    assert lines[0] == "grid cases on both sides: 1; pass before 1, after 0"
    assert lines[1] == (
        "  a 1.1 (seed 1004) falls short (after: precision 0.9890): precision 0.9910 -> 0.9890"
    )
    # precision: differences -0.002 and +0.004, mean +0.001, SE std(ddof=1) / sqrt(2) = 0.003
    keys = [("a", 1.1, 1), ("b", 1.1, 2)]
    first = dict(
        zip(keys, [_row("a", 1, True, 0.991, 0), _row("b", 2, True, 0.98, 0)], strict=True)
    )
    second = dict(
        zip(keys, [_row("a", 1, True, 0.989, 0), _row("b", 2, True, 0.984, 0)], strict=True)
    )
    a, b, se = sweep.paired_means(first, second, keys, "precision")
    assert (a, b) == pytest.approx((0.9855, 0.9865)) and se == pytest.approx(0.003)
    # the count error is compared by its size: |.| 0.02, 0.03 -> 0.01, 0.05
    count = next(line for line in lines if "|count_error|" in line)
    assert "0.0250 -> 0.0300 (+0.0050" in count
    assert not math.isnan(float(count.split("+- ")[1].rstrip(")")))


def test_score_case_scores_as_the_grid_test(sweep):
    grid = sweep._grid_module()
    row = sweep.score_case(grid, "gaussian-blur", 0.1, 1000)
    assert row["pass"] and row["n_true"] == 107 and row["precision"] == 1.0
