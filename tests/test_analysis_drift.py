"""Drift measured, reported, warned about, subtracted on request (issue 15 item 3); a trackpy
CSV analysed from the shell (item 1)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _beads import brownian_tracks

from rollers import analysis
from rollers.cli import main

PIXEL_UM = 0.35
FPS = 24.0


def _table(drift_px):
    truth = brownian_tracks(40, 300, (512, 512), diffusion_px2=0.15, drift_px=drift_px, seed=7)
    return analysis.from_trackpy(truth, pixel_size=PIXEL_UM, fps=FPS)


def _slope(summary_table, **kw):
    curve = analysis.msd(summary_table, max_lag_frames=150, **kw)
    curve = curve[curve["lag_frames"].between(10, 150)]
    return np.polyfit(np.log(curve["t"]), np.log(curve["msd"]), 1)[0]


def test_drift_is_reported_warned_and_subtracted_on_request():
    table = _table((0.08, 0.0))  # 24 px = 8.4 um over 300 frames, like bulk_water's 6.6 um
    with pytest.warns(UserWarning, match="ensemble drift .*--subtract-drift"):
        raw = analysis.analyze_table(table, n_bootstrap=0)
    drift = raw.summary["drift"]
    assert drift["noticeable"] and not drift["subtracted"]
    assert drift["velocity"][0] == pytest.approx(0.08 * PIXEL_UM * FPS, rel=0.1)  # um/s
    assert drift["total_displacement"] == pytest.approx(0.08 * 299 * PIXEL_UM, rel=0.1)
    assert _slope(table) > 1.2  # the drift makes Brownian beads look superdiffusive
    moved = analysis.subtract_drift(table)
    assert _slope(moved) == pytest.approx(1.0, abs=0.1)
    subtracted = analysis.analyze_table(table, n_bootstrap=0, subtract_drift=True)
    assert subtracted.summary["drift"]["subtracted"]
    # Without drift: reported, no warning.
    quiet = analysis.drift_summary(_table((0.0, 0.0)))
    assert not quiet.noticeable and quiet.fraction_of_msd < 0.05


def test_trackpy_csv_from_the_shell(tmp_path, capsys):
    table = _table((0.08, 0.0))
    csv = tmp_path / "tp.csv"
    table[["y", "x", "frame", "particle"]].to_csv(csv)  # as a trackpy user writes it
    assert main(["analyze", str(csv), "--out", str(tmp_path / "a"), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "--pixel-size UM" in err and "--fps HZ" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "a").exists()
    args = ["analyze", str(csv), "--pixel-size", "0.35", "--fps", "24", "--no-figures"]
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    captured = capsys.readouterr()
    assert "warning: the ensemble drift" in captured.err
    assert "drift   = " in captured.out and "not subtracted" in captured.out
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["units"]["length"] == "um" and summary["units"]["time"] == "s"
    assert main([*args, "--subtract-drift", "--out", str(tmp_path / "c")]) == 0
    assert "warning" not in capsys.readouterr().err
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["drift"]["subtracted"]
