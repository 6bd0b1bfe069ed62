"""Bundled reference curves: the loader's rescaling, and a regenerated cheap point of each
study agrees with its bundled curve within statistics (so the curves can't go stale)."""

import math

import numpy as np
import pandas as pd
import pytest
from rollers.simulate.reference_curves import (
    REFERENCE_DIR,
    list_references,
    load_reference,
    nearest_point,
    read_reference,
    write_reference,
)
from rollers.simulate.sweep import expand_tasks, load_config, result_path, write_result
from rollers.simulate.sweep.studies import combine_estimators
from rollers.simulate.sweep.tasks import simulate_and_analyse

from rollers.core import InputError

BUNDLED = (
    "fig3_reduced",
    "fig4_reduced",
    "fig5_reduced",
    "fig3",
    "fig4",
    "fig4_long",
    "fig5",
    "hardcore",
)
CHECK_TIMES = (1.0, 3.0, 10.0, 30.0, 100.0)
Z_MAX = 4.0  # |difference| / combined standard error at every checked time


def _fake_sweep(tmp_path):
    config = load_config(
        {
            "sweep": {"name": "toy", "task": "toy:task"},
            "params": {"B": 5.0},
            "grid": {"rho_pi_l2": [1.0, 2.0], "b": [0.5], "seed": [0, 1, 2]},
        }
    )
    t = np.logspace(-2, 3, 51)
    for task in expand_tasks(config):
        rho, seed = task.params["rho_pi_l2"], task.params["seed"]
        # Ballistic then diffusive, D_T = 1 / rho; the seeds scatter by 1%.
        msd = t**2 / (1 + t * rho / 4) * (1 + 0.01 * (seed - 1))
        curves = pd.DataFrame({"t": t, "msd": msd, "msd_sem": 0.01 * msd})
        write_result(
            result_path(tmp_path / "sweep", task.task_id),
            task_id=task.task_id,
            task=config.task,
            params=task.params,
            curves=curves,
            summary={},
            wall_time_s=0.1,
        )
    return config


def test_loader_rescales_reduced_curves_to_an_experiment(tmp_path):
    config = _fake_sweep(tmp_path)
    write_reference(config, tmp_path / "sweep", tmp_path / "ref" / "toy.parquet")
    assert list_references(tmp_path / "ref") == ["toy"]
    reduced = load_reference("toy", folder=tmp_path / "ref")
    assert reduced.attrs["length_unit"] == "l" and reduced.attrs["study"] == "toy"
    assert set(reduced["n_tasks"]) == {3}
    one = reduced[reduced["rho_pi_l2"] == 2.0]
    t = one["t"].to_numpy()
    np.testing.assert_allclose(one["msd"], t**2 / (1 + t / 2), rtol=1e-12)
    # alpha of the pooled MSD: d log MSD / d log t = 2 - (t/2) / (1 + t/2), sampled on a
    # 0.2-decade sliding fit (curvature error below 0.01).
    alpha_exact = 2 - (t / 2) / (1 + t / 2)
    inner = np.isfinite(one["alpha"].to_numpy())
    assert inner.sum() >= 45
    np.testing.assert_allclose(one["alpha"].to_numpy()[inner], alpha_exact[inner], atol=0.01)

    l_um, v0, b_um = 20.0, 225.0, 10.0
    physical = load_reference("toy", l=l_um, v0=v0, b=b_um, folder=tmp_path / "ref")
    assert physical.attrs["length_unit"] == "um" and physical.attrs["time_unit"] == "s"
    np.testing.assert_allclose(physical["t"], reduced["t"] * l_um / v0)
    np.testing.assert_allclose(physical["msd"], reduced["msd"] * l_um**2)
    np.testing.assert_allclose(physical["msd_sem"], reduced["msd_sem"] * l_um**2)
    np.testing.assert_array_equal(physical["alpha"], reduced["alpha"])
    np.testing.assert_allclose(physical["rho"], reduced["rho_pi_l2"] / (math.pi * l_um**2))
    np.testing.assert_allclose(physical["rho_pi_b2"], reduced["rho_pi_l2"] / 4)
    np.testing.assert_allclose(physical["hard_core"], 0.5 * l_um)
    # l defaults to 2 b (the paper's l ~ 2b) when only the post radius is known.
    from_b = load_reference("toy", v0=v0, b=b_um, folder=tmp_path / "ref")
    pd.testing.assert_frame_equal(from_b, physical)
    chosen = nearest_point(physical, rho_pi_b2=0.45)
    assert set(chosen["rho_pi_l2"]) == {2.0} and len(chosen) == 51


def test_loader_errors_are_one_line(tmp_path):
    _fake = _fake_sweep(tmp_path)
    write_reference(_fake, tmp_path / "sweep", tmp_path / "ref" / "toy.parquet")
    with pytest.raises(InputError, match="give v0"):
        load_reference("toy", l=20.0, folder=tmp_path / "ref")
    with pytest.raises(InputError, match="l \\(interaction range\\) must be > 0"):
        load_reference("toy", l=-1.0, v0=1.0, folder=tmp_path / "ref")
    with pytest.raises(InputError, match="available: \\['toy'\\]"):
        load_reference("fig9", folder=tmp_path / "ref")


def test_bundled_studies_are_there_with_their_config():
    assert set(BUNDLED) <= set(list_references())
    for study in BUNDLED:
        curves = read_reference(study)
        meta = curves.attrs
        assert meta["study"] == study and meta["length_unit"] == "l"
        assert (REFERENCE_DIR.parents[1] / "configs" / f"{study}.toml").read_text() == meta[
            "config_text"
        ]
        assert curves["n_tasks"].min() >= 3
        assert np.isfinite(curves["msd_sem"]).all()
    total = sum(p.stat().st_size for p in REFERENCE_DIR.glob("*.parquet"))
    assert total < 5e6


def _cheapest_point(curves: pd.DataFrame) -> dict:
    by = curves.attrs["point_columns"]
    first = curves.sort_values(by).iloc[0]
    return {c: first[c] for c in by}


@pytest.mark.parametrize("study", BUNDLED)
def test_regenerated_point_agrees_with_bundled_curve(study):
    bundled = read_reference(study)
    point = _cheapest_point(bundled)
    reference = bundled[(bundled[list(point)] == pd.Series(point)).all(axis=1)]
    params = {**load_config(REFERENCE_DIR.parents[1] / "configs" / f"{study}.toml").params}
    params.update({k: (v.item() if hasattr(v, "item") else v) for k, v in point.items()})
    # New disorder (seed), more realisations of fewer rollers (same expected MSD, honest
    # realisation-to-realisation errors), stopped early: MSD(t <= 100) is unchanged.
    params.update({"seed": 9001, "n_realizations": 8, "n_particles": 16, "t_max": 100.0})
    if "msd_dt" in params:
        # the bundle holds the time-origin average from msd_dt on: compare like with like,
        # over a run long enough that the origins of the start's transient weigh little
        params.update({"n_particles": 8, "t_max": 2000.0})
    fresh, _ = simulate_and_analyse(params)
    if "time_averaged" in fresh:
        fresh = combine_estimators(fresh.assign(task_id="fresh")).drop(columns="task_id")
    for t in CHECK_TIMES:
        new = fresh.iloc[np.argmin(abs(np.log(fresh["t"] / t)))]
        old = reference.iloc[np.argmin(abs(np.log(reference["t"].to_numpy() / t)))]
        assert new["t"] == pytest.approx(old["t"], rel=1e-9)
        z = (new["msd"] - old["msd"]) / math.hypot(new["msd_sem"], old["msd_sem"])
        assert abs(z) < Z_MAX, f"{study} {point} t={t}: MSD {new['msd']:.4g} vs {old['msd']:.4g}"
