"""Every figure function returns a Figure that renders to PNG (Agg, nothing shown)."""

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure
from rollers.analysis import (
    cluster_extent,
    diffusivity_vs_density,
    make_table,
    msd,
    plots,
    radial_density,
    vacf,
)
from rollers.analysis.theory import walkers


@pytest.fixture(scope="module")
def table():
    x, y, _ = walkers(10, 600, step=1.2, D=1.5, dt=1 / 188, seed=0, start_box=300.0)
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(10), 601),
            "frame": np.tile(np.arange(601), 10),
            "x": x.ravel(),
            "y": y.ravel(),
        }
    )
    return make_table(raw, length_unit="um", time_unit="s", dt=1 / 188)


def _png(fig):
    assert isinstance(fig, Figure)
    data = plots.png_bytes(fig, dpi=40)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"


def test_all_figures_render(table):
    m, v = msd(table), vacf(table)
    _png(plots.fig2a({"rho 0": table, "copy": table}, v0=225.0))
    trend, fit = diffusivity_vs_density([(0.0, 2.0), (0.5, 4.0), (0.9, (6.0, 0.4))])
    _png(plots.fig2b(trend, fit, vacfs={"0": v, "0.5": v}))
    _png(plots.fig2b(vacfs=v))
    _png(plots.fig2c({"a": m, "b": (m["t"], 2 * m["msd"])}, shade=(0.1, 1.0)))
    alphas = pd.DataFrame(
        {"rho_pi_b2": [0, 0.5, 0.9], "alpha": [1, 0.8, 0.2], "alpha_sd": [0.05, 0.05, 0.1]}
    )
    _png(plots.fig2d(alphas, rho_c=0.75))
    _png(plots.fig3b({0.1: m, 0.3: (m["t"], m["msd"] ** 0.8)}, times=[0.1, 1.0]))
    _png(plots.fig_alpha_t([("one", m)]))
    extent = cluster_extent(table, 2.4)
    _png(plots.fig1bd(extent, obstacles=np.array([[0.0, 0.0], [100.0, 100.0]])))
    _png(plots.fig1e(pd.DataFrame({"rho_pi_b2": [0.2, 0.9], "l_c_over_L": [1.1, 0.1]})))
    g = radial_density(table, np.array([[150.0, 150.0]]), r_max=60.0, bins=10)
    _png(plots.fig1a(g, l=20.0))


def test_every_figure_draws_into_a_given_axes(table):
    """ax= puts a figure in one panel of the user's own layout; that Figure is returned."""
    m = msd(table)
    figure = Figure()
    panels = figure.subplots(2, 5).ravel()
    extent = cluster_extent(table, 2.4)
    calls = [
        lambda ax: plots.fig2a(table, ax=ax),
        lambda ax: plots.fig2b(vacfs=vacf(table), ax=ax),
        lambda ax: plots.fig2c({"a": m}, ax=ax),
        lambda ax: plots.fig2d(pd.DataFrame({"rho_pi_b2": [0, 1], "alpha": [1, 0.5]}), ax=ax),
        lambda ax: plots.fig3b({0.1: m}, times=[0.1], ax=ax),
        lambda ax: plots.fig_alpha_t([("one", m)], ax=ax),
        lambda ax: plots.fig1bd(extent, ax=ax),
        lambda ax: plots.fig1e(pd.DataFrame({"rho_pi_b2": [0.2], "l_c_over_L": [1.0]}), ax=ax),
        lambda ax: plots.fig1a(radial_density(table, np.array([[150.0, 150.0]]), 60.0), ax=ax),
    ]
    for call, ax in zip(calls, panels, strict=False):
        assert call(ax) is figure
        assert ax.has_data() or ax.images
    _png(figure)
