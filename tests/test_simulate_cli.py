"""``rollers simulate``: reduced and physical units, Parquet output, refused input."""

import numpy as np
import pytest
from rollers.analysis import read_table
from rollers.simulate import SimParams

from rollers.cli import main

ARGS = ["--box", "10", "--n-particles", "4", "--t-max", "2", "--dt-out", "0.5", "--no-progress"]


def test_reduced_and_physical_units(tmp_path):
    reduced, physical = tmp_path / "r.parquet", tmp_path / "p.parquet"
    assert main(["simulate", "-o", str(reduced), *ARGS]) == 0
    assert main(["simulate", "-o", str(physical), *ARGS, "--l-um", "20", "--v0-um-s", "250"]) == 0
    a, b = read_table(reduced), read_table(physical)
    assert (a.attrs["length_unit"], a.attrs["time_unit"]) == ("l", "l/v0")
    assert (b.attrs["length_unit"], b.attrs["time_unit"]) == ("um", "s")
    np.testing.assert_allclose(b["x"], 20 * a["x"])
    np.testing.assert_allclose(b["t"], a["t"] * 20 / 250)
    assert b.attrs["dt"] == pytest.approx(0.5 * 20 / 250)
    assert SimParams.from_dict(a.attrs["params"]).n_particles == 4


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--rho-pi-l2", "-1"], "rho_pi_l2"),
        (["--t-max", "0"], "t_max"),
        (["--l-um", "20"], "both --l-um and --v0-um-s"),
    ],
)
def test_bad_input_is_one_line_and_no_file(tmp_path, capsys, extra, words):
    out = tmp_path / "x.parquet"
    assert main(["simulate", "-o", str(out), *ARGS, *extra]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_help_explains_units(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = capsys.readouterr().out
    assert "l/v0" in text and "--l-um" in text and "rho pi l^2" in text
