"""Issue 15 item 7: how many detection processes ``processes="auto"`` starts."""

from __future__ import annotations

import os

import pytest
from rollers.tracking.detect import PARALLEL_MIN_PIXEL_FRAMES, worker_count

from rollers.core import InputError


def test_short_movies_run_in_one_process():
    # trackpy's walkthrough movie (bulk_water: 300 frames of 640 x 480) and a short
    # full-frame one: workers would start after one process has finished.
    assert worker_count("auto", 300, (300, 480, 640)) == 1
    assert worker_count("auto", 100, (100, 2048, 2048)) == 1
    assert worker_count("auto", 0, None) == 1


def test_long_movies_use_the_cores_this_process_may_use(monkeypatch):
    frames = int(PARALLEL_MIN_PIXEL_FRAMES / 2048**2) + 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    assert worker_count("auto", frames, (frames, 2048, 2048)) == 3
    assert worker_count("auto", 56_400, (56_400, 2048, 2048)) == 3
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(32)), raising=False)
    assert worker_count("auto", 56_400, (56_400, 2048, 2048)) == 8  # reading limits


@pytest.mark.parametrize("bad", [0, -2, 1.5, True, "two"])
def test_explicit_counts_are_checked(bad):
    assert worker_count(2, 10, (10, 8, 8)) == 2
    with pytest.raises(InputError, match="processes"):
        worker_count(bad, 10, (10, 8, 8))
