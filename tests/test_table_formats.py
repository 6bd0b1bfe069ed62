"""Any trajectory table in (issue 15 item 1): trackpy's CSV/Parquet/HDF5, TrackMate, ours
filtered with pandas; units never guessed."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import trackpy as tp
from rollers.analysis import from_trackpy, msd, read_table, write_table

from rollers.core import InputError

PIXEL_UM = 0.35
FPS = 24.0


def _trackpy_tracks(n_particles=6, n_frames=40, seed=0) -> pd.DataFrame:
    """What trackpy.link returns: y, x, mass..., frame, particle; index = frame."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(n_particles):
        xy = rng.uniform(20, 200, 2) + np.cumsum(rng.normal(0, 0.6, (n_frames, 2)), axis=0)
        for f in range(n_frames):
            rows.append({"y": xy[f, 1], "x": xy[f, 0], "mass": 300.0 + p, "frame": f})
    features = pd.DataFrame(rows)
    tp.quiet()
    return tp.link(features, 3.0)


def _expected_msd(tracks):
    table = from_trackpy(tracks, pixel_size=PIXEL_UM, fps=FPS)
    return msd(table, max_lag_frames=10)["msd"].to_numpy()


def test_trackpy_csv_needs_units_then_reads(tmp_path):
    tracks = _trackpy_tracks()
    path = tmp_path / "tp.csv"
    tracks.to_csv(path)  # with trackpy's frame index as an unnamed-or-'frame' column
    with pytest.raises(InputError, match=r"--pixel-size UM .* --fps HZ"):
        read_table(path)
    table = read_table(path, pixel_size=PIXEL_UM, fps=FPS)
    assert table.attrs["length_unit"] == "px" and table.attrs["pixel_size"] == PIXEL_UM
    np.testing.assert_allclose(msd(table, max_lag_frames=10)["msd"], _expected_msd(tracks))
    # Explicit units instead of a calibration: statistics per px and frame.
    per_frame = read_table(path, length_unit="px", time_unit="frame")
    assert per_frame.attrs["time_unit"] == "frame" and per_frame.attrs["pixel_size"] is None
    with pytest.raises(InputError, match="--fps HZ, or --time-unit frame"):
        read_table(path, pixel_size=PIXEL_UM)


def test_plain_parquet_and_features_without_particle(tmp_path):
    tracks = _trackpy_tracks()
    path = tmp_path / "tp.parquet"
    tracks.to_parquet(path)
    table = read_table(path, pixel_size=PIXEL_UM, fps=FPS)
    np.testing.assert_allclose(msd(table, max_lag_frames=10)["msd"], _expected_msd(tracks))
    tracks.drop(columns="particle").to_csv(tmp_path / "features.csv", index=False)
    with pytest.raises(InputError, match="link them first"):
        read_table(tmp_path / "features.csv", pixel_size=PIXEL_UM, fps=FPS)


def test_our_table_filtered_with_pandas_and_saved_with_to_parquet(tmp_path):
    table = from_trackpy(_trackpy_tracks(), pixel_size=PIXEL_UM, fps=FPS)
    write_table(table, tmp_path / "ours.parquet")
    ours = read_table(tmp_path / "ours.parquet")
    filtered = ours[ours["particle"] % 2 == 0].sample(frac=1.0, random_state=1)
    filtered.to_parquet(tmp_path / "filtered.parquet")  # pandas keeps attrs
    back = read_table(tmp_path / "filtered.parquet")
    assert back.attrs["pixel_size"] == PIXEL_UM and back.attrs["length_unit"] == "px"
    assert set(back["particle"]) == set(filtered["particle"]) and len(back) == len(filtered)
    # A calibration that contradicts the file's is refused, one that agrees is fine.
    with pytest.raises(InputError, match=r"pixel_size = 0\.35, --pixel-size says 1\.15"):
        read_table(tmp_path / "ours.parquet", pixel_size=1.15)
    assert read_table(tmp_path / "ours.parquet", pixel_size=PIXEL_UM).attrs["fps"] == FPS


def test_trackpy_hdf5_store(tmp_path):
    pytest.importorskip("tables")
    tracks = _trackpy_tracks()
    path = tmp_path / "tracks.h5"
    with tp.PandasHDFStore(str(path)) as store:  # one node per frame
        for _, frame in tracks.groupby("frame"):
            store.put(frame.reset_index(drop=True))
    table = read_table(path, pixel_size=PIXEL_UM, fps=FPS)
    np.testing.assert_allclose(msd(table, max_lag_frames=10)["msd"], _expected_msd(tracks))
    single = tmp_path / "single.h5"
    with tp.PandasHDFStoreSingleNode(str(single)) as store:
        for _, frame in tracks.groupby("frame"):
            store.put(frame.reset_index(drop=True))
    assert len(read_table(single, pixel_size=PIXEL_UM, fps=FPS)) == len(tracks)


def test_hdf5_without_pytables_names_the_extra(tmp_path):
    path = tmp_path / "x.h5"
    path.write_bytes(b"\x89HDF\r\n\x1a\n")
    code = (
        "import sys; sys.modules['tables'] = None\n"
        "from rollers.analysis import read_table\n"
        "from rollers.core import InputError\n"
        f"try:\n    read_table({str(path)!r}, pixel_size=1, fps=1)\n"
        "except InputError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pip install 'rollers[hdf5]'" in out.stdout


def _trackmate_xml(path, *, units="micron", pixel=0.35, interval=1 / 24, split=False):
    """A TrackMate model file as TrackMate writes it (the elements this reader uses)."""
    rng = np.random.default_rng(5)
    spots, edges, track_ids = [], {}, []
    spot_id = 0
    truth = []
    for track in range(3):
        xy = rng.uniform(5, 40, 2) + np.cumsum(rng.normal(0, 0.5, (12, 2)), axis=0)
        previous = None
        edges[track] = []
        for frame in range(12):
            spots.append((spot_id, frame, xy[frame, 0], xy[frame, 1]))
            truth.append((track, frame, xy[frame, 0], xy[frame, 1]))
            if previous is not None:
                edges[track].append((previous, spot_id))
            previous = spot_id
            spot_id += 1
        track_ids.append(track)
    if split:  # a second spot in frame 5 of track 0
        spots.append((spot_id, 5, 1.0, 1.0))
        edges[0].append((4, spot_id))
    spots.append((spot_id + 1, 3, 30.0, 30.0))  # an untracked spot: not in the table
    by_frame: dict[int, list] = {}
    for spot in spots:
        by_frame.setdefault(spot[1], []).append(spot)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<TrackMate version="7.11.1">']
    lines.append(f'  <Model spatialunits="{units}" timeunits="sec">')
    lines.append(f'    <AllSpots nspots="{len(spots)}">')
    for frame, items in sorted(by_frame.items()):
        lines.append(f'      <SpotsInFrame frame="{frame}">')
        for sid, f, x, y in items:
            lines.append(
                f'        <Spot ID="{sid}" name="ID{sid}" QUALITY="5.0" POSITION_T="{f * interval}"'
                f' FRAME="{f}" POSITION_X="{x}" POSITION_Y="{y}" POSITION_Z="0.0" />'
            )
        lines.append("      </SpotsInFrame>")
    lines.append("    </AllSpots>")
    lines.append("    <AllTracks>")
    for track, pairs in edges.items():
        lines.append(f'      <Track name="Track_{track}" TRACK_ID="{track}">')
        for source, target in pairs:
            lines.append(f'        <Edge SPOT_SOURCE_ID="{source}" SPOT_TARGET_ID="{target}" />')
        lines.append("      </Track>")
    lines.append("    </AllTracks>")
    lines.append("    <FilteredTracks>")
    for track in track_ids[:2]:  # track 2 was filtered out in TrackMate
        lines.append(f'      <TrackID TRACK_ID="{track}" />')
    lines.append("    </FilteredTracks>")
    lines.append("  </Model>")
    lines.append(
        f'  <Settings><ImageData filename="m.tif" folder="" width="64" height="64" '
        f'nslices="1" nframes="12" pixelwidth="{pixel}" pixelheight="{pixel}" '
        f'voxeldepth="1.0" timeinterval="{interval}" /></Settings>'
    )
    lines.append("</TrackMate>")
    path.write_text("\n".join(lines))
    return pd.DataFrame(truth, columns=["particle", "frame", "x", "y"])


def test_trackmate_xml_in_microns(tmp_path):
    truth = _trackmate_xml(tmp_path / "model.xml")
    table = read_table(tmp_path / "model.xml")  # units and calibration from the file
    assert table.attrs["length_unit"] == "um" and table.attrs["time_unit"] == "s"
    assert table.attrs["pixel_size"] == pytest.approx(0.35)
    assert table.attrs["dt"] == pytest.approx(1 / 24)
    assert sorted(table["particle"].unique()) == [0, 1]  # the filtered tracks only
    expected = truth[truth["particle"] < 2].sort_values(["particle", "frame"])
    np.testing.assert_allclose(table["x"], expected["x"])
    with pytest.raises(InputError, match="frame rate 24, --fps says 30"):
        read_table(tmp_path / "model.xml", fps=30)


def test_trackmate_xml_in_pixels_and_splits(tmp_path):
    _trackmate_xml(tmp_path / "px.xml", units="pixel", pixel=1.0, interval=1.0)
    table = read_table(tmp_path / "px.xml", pixel_size=0.5)
    assert table.attrs["length_unit"] == "px" and table.attrs["pixel_size"] == 0.5
    assert table.attrs["fps"] == pytest.approx(1.0)
    _trackmate_xml(tmp_path / "split.xml", split=True)
    with pytest.raises(InputError, match="two spots in frame 5"):
        read_table(tmp_path / "split.xml")


def test_trackmate_spots_csv_with_units_row(tmp_path):
    truth = _trackmate_xml(tmp_path / "model.xml")
    rows = [
        ["LABEL", "ID", "TRACK_ID", "QUALITY", "POSITION_X", "POSITION_Y", "POSITION_T", "FRAME"],
        ["Label", "Spot ID", "Track ID", "Quality", "X", "Y", "T", "Frame"],
        ["Label", "Spot ID", "Track ID", "Quality", "X", "Y", "T", "Frame"],
        ["", "", "", "(quality)", "(micron)", "(micron)", "(sec)", ""],
    ]
    for i, row in enumerate(truth.itertuples()):
        rows.append([f"ID{i}", i, row.particle, 5.0, row.x, row.y, row.frame / 24, row.frame])
    rows.append(["ID999", 999, "", 1.0, 3.0, 3.0, 0.0, 0])  # untracked spot: no TRACK_ID
    pd.DataFrame(rows[1:], columns=rows[0]).to_csv(tmp_path / "spots.csv", index=False)
    table = read_table(tmp_path / "spots.csv")
    assert table.attrs["length_unit"] == "um" and table.attrs["dt"] == pytest.approx(1 / 24)
    assert len(table) == len(truth)
    # TrackMate 6: one header row, no units: the flags are needed.
    pd.DataFrame(rows[4:-1], columns=rows[0]).to_csv(tmp_path / "old.csv", index=False)
    with pytest.raises(InputError, match="--length-unit um"):
        read_table(tmp_path / "old.csv")
    assert read_table(tmp_path / "old.csv", length_unit="um", fps=24).attrs["dt"] == 1 / 24


def test_unknown_format_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_table(tmp_path / "none.csv")
    (tmp_path / "t.xlsx").write_bytes(b"x")
    with pytest.raises(InputError, match="unknown table format"):
        read_table(tmp_path / "t.xlsx")
