"""The trajectory-table contract: construction, validation and the Parquet round trip."""

import numpy as np
import pandas as pd
import pytest
from rollers.analysis import concat_tables, cut_window, make_table, read_table, write_table

from rollers.core import InputError


def _raw(n_particles=3, n_frames=5):
    rows = [
        {"particle": p, "frame": f, "x": float(p + f), "y": float(2 * f)}
        for p in range(n_particles)
        for f in range(n_frames)
    ]
    return pd.DataFrame(rows).sample(frac=1.0, random_state=0)


def _table(**kw):
    return make_table(_raw(), length_unit="um", time_unit="s", dt=0.01, **kw)


def test_make_table_sorts_and_fills_metadata():
    table = _table(pixel_size=1.15, fps=100.0, source="test", params={"a": 1})
    assert list(table["particle"]) == sorted(table["particle"])
    assert table["frame"].dtype == np.int64 and table["x"].dtype == np.float64
    assert table.attrs["length_unit"] == "um" and table.attrs["dt"] == 0.01
    assert table.attrs["params"] == {"a": 1}


def test_parquet_round_trip_keeps_metadata(tmp_path):
    table = _table(window=(0, 10, 0, 20), params={"nested": {"k": [1, 2]}})
    path = tmp_path / "t.parquet"
    write_table(table, path)
    back = read_table(path)
    pd.testing.assert_frame_equal(back, table)
    assert back.attrs == table.attrs
    assert not list(tmp_path.glob(".*part*")), "temporary file left behind"


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.drop(columns="x"), "missing column"),
        (lambda d: d.assign(x=np.where(d.index == 3, np.nan, d.x)), "'x' holds 1 NaN"),
        (lambda d: pd.concat([d, d.iloc[:1]]), "duplicate (particle, frame)"),
        (lambda d: d.assign(frame=d.frame + 0.5), "non-integer"),
    ],
)
def test_bad_tables_name_the_problem(mutate, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make_table(mutate(_raw()), length_unit="um", time_unit="s", dt=0.01)


def test_unknown_unit_and_bad_dt():
    with pytest.raises(InputError, match="length_unit"):
        make_table(_raw(), length_unit="furlong", time_unit="s", dt=0.01)
    with pytest.raises(InputError, match="dt must be a positive"):
        make_table(_raw(), length_unit="um", time_unit="s", dt=-1)


def test_non_monotonic_t_rejected():
    raw = _raw().sort_values(["particle", "frame"])
    raw["t"] = -raw["frame"].astype(float)
    with pytest.raises(InputError, match="'t' is not increasing"):
        make_table(raw, length_unit="l", time_unit="l/v0", dt=1.0, uniform=False)


def test_unsorted_table_rejected_by_validate():
    from rollers.analysis import validate_table

    table = _table()
    shuffled = table.iloc[::-1].reset_index(drop=True)
    shuffled.attrs = table.attrs
    with pytest.raises(InputError, match="not sorted"):
        validate_table(shuffled)


def test_concat_relabels_and_marks_realisations():
    joined = concat_tables([_table(), _table()])
    assert joined["particle"].nunique() == 6
    assert set(joined["realization"]) == {0, 1}


def test_cut_window_frames_and_space():
    table = _table()
    cut = cut_window(table, frames=(1, 3), x=(0.0, 3.0))
    assert set(cut["frame"]) <= {1, 2}
    assert (cut["x"] < 3).all()
    assert cut.attrs["window"][:2] == [0.0, 3.0]


def test_read_foreign_parquet_is_clear_error(tmp_path):
    path = tmp_path / "plain.parquet"
    _raw().to_parquet(path)
    with pytest.raises(InputError, match="does not say its units; give --pixel-size"):
        read_table(path)


def test_make_table_without_copy_reuses_sorted_input():
    raw = _raw().sort_values(["particle", "frame"]).reset_index(drop=True)
    table = make_table(raw, length_unit="um", time_unit="s", dt=0.01, copy=False)
    assert table is raw
    assert table.attrs["length_unit"] == "um"


def test_make_table_copy_leaves_input_untouched():
    raw = _raw()
    before = raw.copy()
    make_table(raw, length_unit="um", time_unit="s", dt=0.01)
    pd.testing.assert_frame_equal(raw, before)
    assert raw.attrs == {}
