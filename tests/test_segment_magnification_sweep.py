"""scripts/segment_magnification_sweep.py: the robustness grid at other post radii."""

from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "segment_magnification_sweep.py"


@pytest.fixture(scope="module")
def sweep(load_script):
    return load_script(SCRIPT)


def test_pictures_hold_about_the_grid_s_posts(sweep):
    assert sweep.picture_size(8.7, 8.7) == 512
    assert sweep.picture_size(5.0, 8.7) == 320  # (512 * 5 / 8.7 = 294) to a multiple of 64
    assert sweep.picture_size(2.0, 8.7) == 256  # never below 256^2
    assert sweep.picture_size(24.0, 8.7) == 1408


def test_shortfalls_name_each_missed_target():
    import independent_posts as ip

    good = {
        "precision": 0.995,
        "recall_findable": 0.992,
        "rms_isolated": 0.05,
        "rms_neighboured": 0.4,
        "count_error": -0.01,
        "area_error_vs_union": 0.005,
    }
    assert ip.shortfalls(good, 0.45) == []
    assert ip.shortfalls({**good, "recall_findable": 0.96}, 1.1) == []  # 0.95 above 0.45
    bad = {**good, "precision": 0.98, "recall_findable": 0.96, "count_error": 0.05}
    assert ip.shortfalls(bad, 0.45) == [
        "precision 0.9800",
        "recall 0.9600",
        "corrected count +5.0%",
    ]
    # no isolated post (a dense picture): that RMS is not judged, as in the grid test
    assert ip.shortfalls({**good, "rms_isolated": float("nan")}, 0.1) == []
    assert ip.shortfalls({**good, "rms_isolated": 0.2, "area_error_vs_union": 0.03}, 0.1) == [
        "RMS isolated 0.200 px",
        "area +3.0%",
    ]


def test_one_case_prints_its_row_and_the_tally(sweep, capsys):
    argv = ["--radii", "5", "--densities", "0.1", "--appearances", "tanh-sharp", "--fit-radius"]
    assert sweep.main(argv) == 0
    printed = capsys.readouterr().out
    row = next(line for line in printed.splitlines() if line.startswith("| 5 | tanh-sharp |"))
    assert row.split(" | ")[9] == "agree"  # count and area agree on a case meeting every target
    assert (
        "R 5 px, rho pi b^2 0.1: 1 of 1 meet every target; corrected count short in 0, "
        "the self-check disagreeing in 0 of them and in 0 of the others"
    ) in printed


def test_snr_changes_only_the_noise_amplitude():
    """``--snr`` keeps the posts and the noise pattern of the default run (the docstring)."""
    import dataclasses

    import independent_posts as ip
    import numpy as np

    base = ip.APPEARANCES["gaussian-blur"]

    def picture(snr):
        return ip.render(dataclasses.replace(base, snr=snr), 0.1, 256, seed=11).image

    clean = picture(1e12)
    np.testing.assert_allclose(picture(10.0) - clean, 2.0 * (picture(20.0) - clean), atol=1e-9)
    assert np.std(picture(20.0) - clean) > 0.1  # there is noise to scale


def test_snr_must_be_positive(sweep, capsys):
    with pytest.raises(SystemExit) as stop:
        sweep.main(["--snr", "0"])
    assert stop.value.code == 2
    assert "--snr must be > 0, got 0.0" in capsys.readouterr().err


def test_count_limit_experiment_prints_each_limit(load_script, capsys):
    experiment = load_script(SCRIPT.parent / "count_limit_experiment.py")
    argv = ["--densities", "0.3", "--appearances", "tanh-sharp", "--size", "256"]
    assert experiment.main([*argv, "--limits", "0.03", "0.06", "--mc-posts", "3000"]) == 0
    printed = capsys.readouterr().out
    assert "tanh-sharp 0.3 (snr 20): 0.03: " in printed and " 0.06: " in printed
    assert "rho pi b^2 0.3, 1 pictures: 0.03: " in printed
