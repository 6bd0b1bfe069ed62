"""The experiment description: units, unknown keys, missing files, frame-size mismatch."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile

from rollers.core import InputError
from rollers.experiment import (
    LENGTH_UNITS_UM,
    PIXEL_SIZE_UNITS,
    RATE_UNITS_HZ,
    load_experiment,
    parse_quantity,
)


def _movie(path: Path, shape=(40, 50), n=3) -> Path:
    tifffile.imwrite(path, np.zeros((n, *shape), np.uint8), photometric="minisblack")
    return path


def _posts(path: Path, shape=(40, 50)) -> Path:
    assert cv2.imwrite(str(path), np.zeros(shape, np.uint8))
    return path


def _toml(folder: Path, body: str, name: str = "exp.toml") -> Path:
    path = folder / name
    path.write_text(body)
    return path


BASE = """
name = "t"
[camera]
pixel_size = "1.15 um/px"
fps = 188
[sample]
roller_radius = "2.4 um"
post_radius = "0.01 mm"
"""


@pytest.fixture
def folder(tmp_path):
    _movie(tmp_path / "m0.tif")
    _posts(tmp_path / "p0.png")
    return tmp_path


def test_reads_units_and_resolves_paths(folder):
    path = _toml(folder, BASE + '[[movie]]\npath = "m0.tif"\nposts = "p0.png"\nfps = "0.1 kHz"\n')
    experiment = load_experiment(
        path, detection_signature=lambda **k: None, segmentation_signature=lambda **k: None
    )
    (acq,) = experiment.acquisitions
    assert acq.pixel_size_um == pytest.approx(1.15)
    assert acq.post_radius_um == pytest.approx(10.0)
    assert acq.fps == pytest.approx(100.0)  # movie entry overrides the camera
    assert acq.movie == (folder / "m0.tif").resolve() and acq.posts.name == "p0.png"
    assert acq.name == "m0" and experiment.name == "t"


def test_posts_from_movie_and_several_movies(folder):
    _movie(folder / "m1.tif")
    body = BASE + '[[movie]]\npath = "m0.tif"\nposts = "p0.png"\n[[movie]]\npath = "m1.tif"\n'
    experiment = load_experiment(_toml(folder, body))
    assert [a.name for a in experiment.acquisitions] == ["m0", "m1"]
    assert experiment.acquisitions[1].posts is None


def test_folder_of_tomls_is_merged(folder):
    _movie(folder / "m1.tif")
    sub = folder / "exp"
    sub.mkdir()
    _toml(sub, BASE + '[[movie]]\npath = "../m0.tif"\nname = "a"\n', "a.toml")
    _toml(sub, BASE + '[[movie]]\npath = "../m1.tif"\nname = "b"\n', "b.toml")
    experiment = load_experiment(sub)
    assert [a.name for a in experiment.acquisitions] == ["a", "b"]
    assert len(experiment.sources) == 2


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("\ncolour = 3\n", "unknown key 'colour'"),
        ("\n[detection]\nnot_a_parameter = 1\n", "unknown key 'detection.not_a_parameter'"),
        ('\n[compare]\nsource = "guess"\n', "compare.source"),
    ],
)
def test_unknown_keys_fail_naming_the_key(folder, edit, message):
    def detection(movie, *, diameter=5, minmass=0.0):
        return None

    body = BASE + edit + '[[movie]]\npath = "m0.tif"\n'
    # TOML puts keys after a [table] header into it; put top-level keys before tables.
    if edit.startswith("\ncolour"):
        body = edit + BASE + '[[movie]]\npath = "m0.tif"\n'
    with pytest.raises(InputError, match=message.replace(".", r"\.")):
        load_experiment(_toml(folder, body), detection_signature=detection)


@pytest.mark.parametrize(
    ("replace", "message"),
    [
        ('pixel_size = "1.15 um/px"', 'pixel_size = "1.15 s"'),
        ('roller_radius = "2.4 um"', 'roller_radius = "2.4 kg"'),
        ("fps = 188", 'fps = "188 um"'),
        ("fps = 188", "fps = -3"),
        ("fps = 188", "fps = true"),
        ("fps = 188", 'fps = "fast"'),
    ],
)
def test_wrong_units_or_types_fail_naming_the_key(folder, replace, message):
    body = BASE.replace(replace, message) + '[[movie]]\npath = "m0.tif"\n'
    key = message.split(" =")[0]
    with pytest.raises(InputError, match=key):
        load_experiment(_toml(folder, body))


def test_missing_files_fail_naming_the_file(folder):
    body = BASE + '[[movie]]\npath = "nope.tif"\n'
    with pytest.raises(InputError, match=r"nope\.tif: movie not found"):
        load_experiment(_toml(folder, body))
    body = BASE + '[[movie]]\npath = "m0.tif"\nposts = "gone.png"\n'
    with pytest.raises(InputError, match=r"gone\.png: post image not found"):
        load_experiment(_toml(folder, body))
    with pytest.raises(InputError, match="no such experiment"):
        load_experiment(folder / "absent.toml")


def test_missing_required_setting_and_movie(folder):
    body = BASE.replace("fps = 188\n", "") + '[[movie]]\npath = "m0.tif"\n'
    with pytest.raises(InputError, match=r"missing camera\.fps"):
        load_experiment(_toml(folder, body))
    with pytest.raises(InputError, match=r"\[\[movie\]\]"):
        load_experiment(_toml(folder, BASE))


def test_frame_size_mismatch_fails_naming_both_files(folder):
    _posts(folder / "big.png", shape=(41, 50))
    body = BASE + '[[movie]]\npath = "m0.tif"\nposts = "big.png"\n'
    with pytest.raises(InputError, match=r"m0\.tif: frames are 50x40 px but the post image"):
        load_experiment(_toml(folder, body))


def test_duplicate_names_and_bad_toml(folder):
    body = BASE + '[[movie]]\npath = "m0.tif"\n[[movie]]\npath = "m0.tif"\n'
    with pytest.raises(InputError, match="two movies are named 'm0'"):
        load_experiment(_toml(folder, body))
    with pytest.raises(InputError, match="not valid TOML"):
        load_experiment(_toml(folder, "name = = 3"))


def test_parse_quantity_conversions():
    assert parse_quantity("r", "2 mm", LENGTH_UNITS_UM, "um") == pytest.approx(2000.0)
    assert parse_quantity("p", "1150 nm/px", PIXEL_SIZE_UNITS, "um/px") == pytest.approx(1.15)
    assert parse_quantity("f", "1 kHz", RATE_UNITS_HZ, "Hz") == pytest.approx(1000.0)
    assert parse_quantity("f", 25, RATE_UNITS_HZ, "Hz") == 25.0
    with pytest.raises(InputError, match="r: unit 'px' is not one of"):
        parse_quantity("r", "3 px", LENGTH_UNITS_UM, "um")


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (BASE + '[[movie]]\npath = "missing.tif"\n', "missing.tif: movie not found"),
        ("unknown = 1\n" + BASE + '[[movie]]\npath = "m0.tif"\n', "unknown key 'unknown'"),
        (
            BASE.replace("fps = 188", 'fps = "188 um"') + '[[movie]]\npath = "m0.tif"\n',
            "camera.fps",
        ),
        (BASE + '[analysis]\nbins = 3\n[[movie]]\npath = "m0.tif"\n', "analysis.bins"),
        (BASE + '[[movie]]\npath = "m0.tif"\nposts = "big.png"\n', "frames are 50x40 px"),
    ],
)
def test_cli_fails_before_any_work_with_one_line(folder, capsys, body, message):
    from rollers.cli import main

    _posts(folder / "big.png", shape=(60, 60))
    out = folder / "out"
    assert main(["run", str(_toml(folder, body)), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("rollers run: error: ") and message in error
    assert "\n" not in error
    assert not out.exists()  # nothing was started
