"""`rollers analyze`: summary.json, figures, and clean failure on bad input."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from rollers.analysis import make_table, summarize, write_table
from rollers.analysis.theory import walkers
from rollers.lattice import Lattice, save_lattice

from rollers.cli import main

KEYS = {
    "v0",
    "D_half",
    "D_half_sd",
    "D_fit",
    "D_fit_sd",
    "t_half",
    "alpha",
    "alpha_sd",
    "alpha_windows",
    "l_c",
    "L",
    "l_c_over_L",
    "counts",
    "units",
    "assumed",
    "version",
}


def _table(n=16, frames=1200, seed=0):
    fps = 188.0
    x, y, _ = walkers(n, frames - 1, step=240 / fps, D=1.5, dt=1 / fps, seed=seed, start_box=1000.0)
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(n), frames),
            "frame": np.tile(np.arange(frames), n),
            "x": x.ravel(),
            "y": y.ravel(),
        }
    )
    raw = raw[np.random.default_rng(seed).random(len(raw)) > 0.02]
    return make_table(raw, length_unit="um", time_unit="s", dt=1 / fps, fps=fps, source="test")


@pytest.fixture(scope="module")
def table_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "tracks.parquet"
    write_table(_table(), path)
    return path


def test_analyze_writes_summary_and_figures(table_path, tmp_path, capsys):
    out = tmp_path / "result"
    assert main(["analyze", str(table_path), "--out", str(out), "--bootstrap", "20"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert KEYS <= set(summary)
    assert summary["units"] == {
        "length": "um",
        "time": "s",
        "speed": "um/s",
        "D": "1/s",
        "msd": "um^2",
    }
    assert summary["counts"]["particles"] == 16
    assert summary["v0"] == pytest.approx(240, rel=0.02)
    assert summary["D_fit"] == pytest.approx(1.5, rel=0.3)
    assert summary["D_half_sd"] > 0 and summary["n_bootstrap"] == 20
    assert 0 < summary["l_c_over_L"] <= 1.5
    names = {p.name for p in out.iterdir()}
    assert {
        "summary.json",
        "fig2a_speed_pdf.png",
        "fig2b_vacf.png",
        "fig2c_msd.png",
        "fig3b_alpha_t.png",
        "fig1bd_clusters.png",
    } <= names
    assert not [n for n in names if n.startswith(".")], "temporary file left behind"
    assert "D_half" in capsys.readouterr().out


def test_analyze_with_obstacles(table_path, tmp_path):
    rng = np.random.default_rng(1)
    lattice = Lattice(
        centers=rng.uniform(-500, 1500, (8, 2)),
        l=20.0,
        b=10.0,
        window=(-1500.0, 2500.0, -1500.0, 2500.0),
        length_unit="um",
    )
    lattice_path = tmp_path / "posts.json"
    save_lattice(lattice, lattice_path)
    out = tmp_path / "with_posts"
    code = main(
        [
            "analyze",
            str(table_path),
            "--obstacles",
            str(lattice_path),
            "--out",
            str(out),
            "--bootstrap",
            "0",
            "--no-figures",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["obstacles"]["n"] == 8 and summary["alpha_windows"]["b"] == 10.0
    assert "radial_range_l" in summary and summary["D_half_sd"] is None
    assert {p.name for p in out.iterdir()} == {"summary.json"}
    bad = tmp_path / "posts_px.json"
    save_lattice(lattice.scaled(1.0, "px"), bad)
    assert (
        main(["analyze", str(table_path), "--obstacles", str(bad), "--out", str(tmp_path / "x")])
        == 2
    )


def _no_x_table(path):
    frame = pd.DataFrame({"particle": [0, 0, 0], "frame": [0, 1, 2], "y": [0.0, 1.0, 2.0]})
    arrow = pa.Table.from_pandas(frame, preserve_index=False)
    meta = {
        b"rollers": json.dumps(
            {"length_unit": "um", "time_unit": "s", "dt": 0.1, "uniform": True}
        ).encode()
    }
    pq.write_table(arrow.replace_schema_metadata(meta), path)


def test_table_without_x_exits_2_and_writes_nothing(tmp_path):
    path = tmp_path / "no_x.parquet"
    _no_x_table(path)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "rollers", "analyze", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing column" in lines[0] and "'x'" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_missing_file_and_help(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "nope.parquet"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["analyze", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for word in ("summary.json", "Units", "D_half", "--obstacles", "default"):
        assert word in text


def test_summarize_is_json_ready():
    summary = summarize(_table(n=6, frames=600), n_bootstrap=0)
    json.dumps(summary, allow_nan=False)
    assert summary["D_half_sd"] is None and summary["counts"]["rows"] > 0
