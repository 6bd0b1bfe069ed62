"""Velocities (gap-aware), speed PDF and typical speed (Fig. 2a)."""

import numpy as np
import pandas as pd
import pytest
from rollers.analysis import make_table, speed_pdf, typical_speed, velocities
from rollers.analysis.theory import walkers

from rollers.core import InputError


def test_velocities_never_difference_across_a_missing_frame():
    raw = pd.DataFrame(
        {
            "particle": [0, 0, 0, 0, 1, 1],
            "frame": [0, 1, 3, 4, 0, 2],
            "x": [0.0, 1.0, 3.0, 4.0, 10.0, 12.0],
            "y": [0.0, 0.0, 0.0, 2.0, 0.0, 0.0],
        }
    )
    table = make_table(raw, length_unit="um", time_unit="s", dt=0.5)
    v1 = velocities(table)
    assert v1[["particle", "frame"]].values.tolist() == [[0, 0], [0, 3]]
    np.testing.assert_allclose(v1["vx"], [2.0, 2.0])  # um per s: 1 um in 0.5 s
    np.testing.assert_allclose(v1["vy"], [0.0, 4.0])
    np.testing.assert_allclose(v1["speed"], [2.0, np.hypot(2, 4)])
    np.testing.assert_allclose(v1["heading"], [0.0, np.arctan2(4, 2)])
    v2 = velocities(table, lag_frames=2)  # 1 -> 3 and 0 -> 2 (particle 1) exist
    assert v2[["particle", "frame"]].values.tolist() == [[0, 1], [1, 0]]
    np.testing.assert_allclose(v2["vx"], [2.0, 2.0])
    assert v1.attrs["length_unit"] == "um"
    with pytest.raises(InputError, match="lag_frames"):
        velocities(table, lag_frames=0)


def test_velocities_of_a_log_sampled_table_use_its_times():
    raw = pd.DataFrame(
        {"particle": 0, "frame": [0, 1, 2], "x": [0.0, 1.0, 11.0], "y": 0.0, "t": [0.0, 1.0, 11.0]}
    )
    table = make_table(raw, length_unit="l", time_unit="l/v0", dt=1.0, uniform=False)
    np.testing.assert_allclose(velocities(table)["speed"], [1.0, 1.0])


def test_speed_pdf_is_normalised_and_peaks_at_v0():
    fps, v0 = 188.0, 240.0
    x, y, _ = walkers(50, 2000, step=v0 / fps, D=1.5, dt=1 / fps, seed=2)
    rng = np.random.default_rng(0)
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(50), 2001),
            "frame": np.tile(np.arange(2001), 50),
            "x": x.ravel() + rng.normal(0, 0.05, x.size),
            "y": y.ravel() + rng.normal(0, 0.05, y.size),
        }
    )
    table = make_table(raw, length_unit="um", time_unit="s", dt=1 / fps)
    centers, density = speed_pdf(table)
    width = centers[1] - centers[0]
    assert density.sum() * width == pytest.approx(1.0)
    assert typical_speed(table) == pytest.approx(v0, rel=0.01)
    assert typical_speed((centers, density)) == typical_speed(table)
    assert typical_speed(velocities(table)) == pytest.approx(v0, rel=0.01)
    with pytest.raises(InputError, match="bins"):
        speed_pdf(table, bins=2)
