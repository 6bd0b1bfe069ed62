"""Every JSON the toolkit writes is standard JSON: no ``NaN``/``Infinity`` tokens.

One helper (:mod:`rollers.core.jsonio`) writes all of it; "not measured" is ``null``.
The files and printed lines of the commands are parsed here with a strict parser (the one
browsers and ``jq`` amount to); the pipeline's own outputs are checked in
``test_pipeline_demo.py`` on the demo run.
"""

import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
from rollers.analysis import make_table, write_table

from rollers.cli import main
from rollers.core.jsonio import dumps_json, loads_json_strict, to_jsonable, write_json


@dataclasses.dataclass
class _Point:
    x: float
    where: Path


def test_non_finite_numbers_become_null_and_numpy_becomes_python():
    value = {
        "nan": math.nan,
        "inf": -math.inf,
        "array": np.array([1.0, np.nan, np.inf]),
        "scalar": np.float32(0.5),
        "count": np.int64(3),
        "flag": np.bool_(True),
        "path": Path("a/b.tif"),
        "point": _Point(np.nan, Path("c")),
        7: (1, 2),
    }
    plain = to_jsonable(value)
    assert plain == {
        "nan": None,
        "inf": None,
        "array": [1.0, None, None],
        "scalar": 0.5,
        "count": 3,
        "flag": True,
        "path": "a/b.tif",
        "point": {"x": None, "where": "c"},
        "7": [1, 2],
    }
    assert type(plain["count"]) is int and type(plain["flag"]) is bool
    assert loads_json_strict(dumps_json(value)) == plain


def test_unknown_types_are_refused_not_stringified(tmp_path):
    with pytest.raises(TypeError, match="object"):
        to_jsonable({"x": object()})
    with pytest.raises(TypeError):
        write_json(tmp_path / "x.json", {"x": object()})
    assert not (tmp_path / "x.json").exists()


def test_the_strict_parser_refuses_nan_tokens():
    with pytest.raises(ValueError, match="NaN"):
        loads_json_strict('{"a": NaN}')
    assert json.loads('{"a": NaN}')["a"] != 0  # what Python's default parser lets through


def _short_table():
    """Two rollers over 40 frames: too short for alpha and the VACF half-time (NaN)."""
    frames = np.arange(40)
    rows = [
        {"particle": p, "frame": int(k), "x": 2.0 * k + 50 * p, "y": 0.1 * k}
        for p in range(2)
        for k in frames
    ]
    return make_table(pd.DataFrame(rows), length_unit="um", time_unit="s", dt=1 / 188.0)


def test_command_outputs_parse_strictly(tmp_path, capsys, strict_json_files):
    table = tmp_path / "short.parquet"
    write_table(_short_table(), table)
    assert main(["analyze", str(table), "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    summary = loads_json_strict((tmp_path / "out" / "summary.json").read_text())
    assert any(value is None for value in summary.values())  # NaN statistics came out null
    capsys.readouterr()

    # Three bright posts (b = 10 um at 1.15 um/px): a picture with no post exits 3 and
    # writes nothing, so it would not exercise the lattice files.
    rows, cols = np.mgrid[:128, :128]
    image = np.full((128, 128), 1000.0)
    for col, row in [(30, 40), (90, 35), (60, 95)]:
        image += 3000 / (1 + np.exp((np.hypot(cols - col, rows - row) - 8.7) / 0.8))
    image = np.random.default_rng(0).normal(image, 20).clip(0, 65535)
    picture = tmp_path / "posts.png"
    cv2.imwrite(str(picture), image.astype(np.uint16))
    lattice = tmp_path / "posts.json"
    args = ["lattice", str(picture), "--pixel-size", "1.15", "-o", str(lattice), "--json"]
    assert main([*args, "--post-radius-um", "10"]) == 0
    printed = capsys.readouterr().out
    loads_json_strict(printed)
    assert strict_json_files(tmp_path) >= 3
