"""SimParams validation, output sampling, table contract and reproducibility."""

import numpy as np
import pandas as pd
import pytest
from rollers.analysis import validate_table
from rollers.simulate import SimParams, realization_setup, simulate

from rollers.core import InputError

SMALL = {"box": 12.0, "n_particles": 6, "t_max": 3.0, "dt_out": 0.5, "rho_pi_l2": 1.0}


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"rho_pi_l2": -0.1}, "rho_pi_l2"),
        ({"b": 1.5}, "exceeds the interaction range"),
        ({"t_max": 0.0}, "t_max"),
        ({"t_max": 1.0, "dt_out": 2.0}, "dt_out = 2 exceeds t_max"),
        ({"B": -1.0}, "B"),
        ({"D": -1.0}, "rotational diffusivity"),
        ({"box": 2.0}, "box side 2"),
        ({"n_particles": 0}, "n_particles"),
        ({"placement": "inside"}, "placement"),
        ({"dt_out": None}, "exactly one of dt_out"),
        ({"points_per_decade": 5}, "exactly one of dt_out"),
        ({"rho_pi_l2": 30.0}, "free area fraction"),
        ({"tol": 1e-2}, "tol = 0.01 is looser than 0.001"),
        ({"tol": 0.0}, "tol"),
    ],
)
def test_bad_parameters_say_which_and_why(kwargs, words):
    with pytest.raises(InputError, match=words):
        SimParams(**kwargs)


def test_output_times_uniform_and_log():
    assert np.allclose(SimParams(t_max=1.0, dt_out=0.25).output_times(), [0, 0.25, 0.5, 0.75, 1])
    log = SimParams(t_max=100.0, dt_out=None, points_per_decade=2, log_t_min=0.1).output_times()
    assert np.allclose(log, [0, 0.1, 0.316227766, 1, 3.16227766, 10, 31.6227766, 100])


def test_table_contract_and_params_remake_it():
    params = SimParams(**SMALL, seed=4)
    table = simulate(params, progress=False)
    validate_table(table)
    assert table.attrs["length_unit"] == "l" and table.attrs["time_unit"] == "l/v0"
    assert list(table.columns) == ["particle", "frame", "x", "y", "t", "theta", "realization"]
    assert table["particle"].nunique() == 6 and table["frame"].max() == 6
    remade = SimParams.from_dict(table.attrs["params"])
    assert remade == params
    again = simulate(remade, engine=table.attrs["params"]["engine"], progress=False)
    pd.testing.assert_frame_equal(table, again)  # same seed, same table


def test_log_sampled_table_is_marked_non_uniform():
    params = SimParams(**{**SMALL, "dt_out": None}, points_per_decade=4, log_t_min=0.1)
    table = simulate(params, progress=False)
    assert table.attrs["uniform"] is False
    assert np.allclose(table.loc[table.particle == 0, "t"], params.output_times())


def test_realisations_draw_different_obstacles_and_starts():
    params = SimParams(**SMALL, n_realizations=2, seed=1)
    first, start0, _, _ = realization_setup(params, 0)
    second, start1, _, _ = realization_setup(params, 1)
    assert first.n != second.n or not np.allclose(first.centers, second.centers)
    assert not np.allclose(start0, start1)
    table = simulate(params, progress=False)
    assert sorted(table["realization"].unique()) == [0, 1]
    assert table["particle"].nunique() == 12
    other_seed = simulate(SimParams(**SMALL, n_realizations=2, seed=2), progress=False)
    assert not np.allclose(table["x"], other_seed["x"])


def test_outside_placement_avoids_discs_and_cores():
    from scipy.spatial import cKDTree

    for b, radius in ((None, 1.0), (0.5, 0.5)):
        params = SimParams(box=20.0, n_particles=300, rho_pi_l2=2.05, b=b)
        lattice, start, _, _ = realization_setup(params, 0)
        tree = cKDTree(lattice.centers, boxsize=lattice.box)
        assert (tree.query(start)[0] > radius).all()
