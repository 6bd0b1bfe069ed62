"""The experiment beside the model: parameter matching, units, reference and on-the-spot curves."""

import json
import math

import numpy as np
import pandas as pd
import pytest
import rollers.simulate.reference_curves as reference_curves
from rollers.simulate.matching import (
    ModelMatch,
    ReferenceUnavailable,
    match_model,
    reference_model_curves,
    simulated_model_curves,
)

from rollers.cli import main
from rollers.core import InputError
from rollers.pipeline.compare_stage import match_from_summary, overlay_figure

SUMMARY = {
    "v0": 240.0,
    "D_half": 3.0,
    "radial_range_l": 21.0,
    "assumed": [],
    "segmentation": {"b_um": 10.0, "rho_pi_b2_count": 0.5},
}


def test_match_uses_the_measured_range_and_converts_the_density():
    match = match_from_summary(SUMMARY, post_radius_um=10.0)
    assert match.l == 21.0 and match.l_source == "radial density"
    assert match.rho_pi_l2 == pytest.approx(0.5 * 2.1**2)
    assert match.b_over_l == pytest.approx(10 / 21)
    assert (match.B, match.B_hc) == (5.0, 100.0)
    assert match.time_unit_s == pytest.approx(21 / 240)


def test_match_falls_back_to_two_b_without_isolated_posts():
    crowded = {**SUMMARY, "assumed": ["radial density: no post is isolated (...); used all"]}
    match = match_from_summary(crowded, post_radius_um=10.0)
    assert match.l == 20.0 and match.l_source.startswith("2 b")
    inside_core = {**SUMMARY, "radial_range_l": 8.0}
    assert match_from_summary(inside_core, post_radius_um=10.0).l == 20.0


def test_match_needs_a_speed_and_a_density():
    with pytest.raises(InputError, match="v0"):
        match_from_summary({**SUMMARY, "v0": None}, 10.0)
    with pytest.raises(InputError, match="density"):
        match_from_summary({**SUMMARY, "segmentation": {}}, 10.0)
    with pytest.raises(InputError, match="post radius b"):
        match_model(v0_um_s=240.0, rho_pi_b2=0.5, b_um=0.0)


def test_simulated_model_is_in_the_experiment_units():
    match = ModelMatch(v0=240.0, l=20.0, b=10.0, rho_pi_b2=0.3, rho_pi_l2=1.2, b_over_l=0.5)
    curves, info = simulated_model_curves(
        match, duration_s=1.0, dt_s=0.01, n_particles=40, n_realizations=1
    )
    assert info["source"] == "simulate" and info["params"]["B"] == 5.0
    assert info["params"]["t_max"] == pytest.approx(1.0 / match.time_unit_s)
    msd = curves["msd"]
    first = msd.iloc[0]
    # Ballistic at short times: MSD = (v0 t)^2 in um^2 (the model turns only near posts).
    assert first["msd"] == pytest.approx((240.0 * first["t"]) ** 2, rel=0.05)
    assert info["v0_model"] == pytest.approx(240.0, rel=0.02)
    assert curves["vacf"]["vacf"].iloc[0] == pytest.approx(1.0)
    assert set(curves) == {"speed_pdf", "msd", "vacf", "alpha_t"}


def test_reference_curves_are_rescaled_and_the_nearest_point_chosen(monkeypatch):
    t = np.logspace(-2, 2, 20)
    rows = []
    for b in (0.3, 0.5, 0.7):
        rows.append(
            pd.DataFrame(
                {
                    "B": 5.0,
                    "rho_pi_l2": 2.05,
                    "b": b,
                    "t": t,
                    "msd": t**2,
                    "msd_sem": 0.0,
                    "alpha": 2.0,
                    "alpha_sem": 0.0,
                }
            )
        )
    bundled = pd.concat(rows, ignore_index=True)
    bundled.attrs = {"point_columns": ["B", "rho_pi_l2", "b"], "length_unit": "l"}
    monkeypatch.setattr(reference_curves, "list_references", lambda folder=None: ["fig5_reduced"])
    monkeypatch.setattr(reference_curves, "read_reference", lambda study, folder=None: bundled)
    # rho pi b^2 = rho pi l^2 (b/l)^2 with l = 20 um: 2.05 x 0.25 = 0.51 -> b = 0.5 l.
    match = ModelMatch(v0=240.0, l=20.0, b=10.0, rho_pi_b2=0.5, rho_pi_l2=2.0, b_over_l=0.5)
    curves, info = reference_model_curves(match)
    assert info["point"]["b"] == 0.5 and info["warnings"] == []
    msd = curves["msd"]
    scale = 20.0 / 240.0
    np.testing.assert_allclose(msd["t"], t * scale)
    np.testing.assert_allclose(msd["msd"], t**2 * 400.0)  # l^2 = 400 um^2


def test_reference_missing_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(reference_curves, "list_references", lambda folder=None: [])
    match = ModelMatch(v0=240.0, l=20.0, b=10.0, rho_pi_b2=0.5, rho_pi_l2=2.0, b_over_l=0.5)
    with pytest.raises(ReferenceUnavailable, match="no bundled reference curves"):
        reference_model_curves(match)


def test_overlay_figure_has_four_panels():
    t = np.linspace(0.01, 1, 30)
    exp = {
        "msd": pd.DataFrame({"t": t, "msd": t}),
        "alpha_t": pd.DataFrame({"t": t, "alpha": t}),
        "vacf": pd.DataFrame({"t": t, "vacf": np.exp(-t)}),
        "speed_pdf": pd.DataFrame({"v": t * 300, "pdf": t}),
    }
    match = ModelMatch(v0=240.0, l=20.0, b=10.0, rho_pi_b2=0.5, rho_pi_l2=2.0, b_over_l=0.5)
    figure = overlay_figure(exp, {"msd": exp["msd"], "alpha_t": exp["alpha_t"]}, match, "m")
    assert len(figure.axes) == 4
    assert math.isclose(figure.axes[3].lines[-1].get_xdata()[0], 240.0)
    json.dumps(match.__dict__)  # the match is stored in compare.json


@pytest.mark.parametrize(
    ("command", "flag"), [("compare", "--source simulate"), ("run", "--compare simulate")]
)
def test_unavailable_reference_is_a_one_line_error_naming_the_commands_flags(
    command, flag, monkeypatch, tmp_path, capsys
):
    import rollers.pipeline.runner as runner

    def unavailable(*args, **kwargs):
        raise ReferenceUnavailable("movie 'm', compare: no bundled reference curves here")

    monkeypatch.setattr(runner, "run_experiment", unavailable)
    monkeypatch.setattr("rollers.commands.compare.load_experiment", lambda path: None)
    monkeypatch.setattr("rollers.commands.run.load_experiment", lambda path: None)
    assert main([command, str(tmp_path / "x.toml"), "--out", str(tmp_path / "out")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"rollers {command}: error: movie 'm', compare: no bundled")
    assert flag in line and "--fallback-simulate" in line
