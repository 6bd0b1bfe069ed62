"""Residence times and their tail exponent, on walks whose residences are known.

The truth is drawn by models other than the simulator: a straight line (every residence
known exactly) and a trap walker (a continuous-time random walk with Pareto waiting times
of a chosen exponent, jumps longer than the escape radius)."""

import numpy as np
import pandas as pd
import pytest
from rollers.analysis import make_table
from rollers.analysis.escape import exit_times, tail_exponent

from rollers.core import InputError


def _table(x, y, particle, dt=1.0):
    frame = np.concatenate([np.arange(n) for n in np.bincount(particle)])
    data = pd.DataFrame({"particle": particle, "frame": frame, "x": x, "y": y})
    return make_table(data, length_unit="l", time_unit="l/v0", dt=dt)


def _trap_walker(mu: float, n_walkers: int, n_steps: int, seed: int) -> pd.DataFrame:
    """Walkers resting for Pareto times (P(tau > t) = (t / 10)^-mu, t >= 10) between
    jumps of length 2, sampled every unit of time."""
    rng = np.random.default_rng(seed)
    xs, ys, ids = [], [], []
    for walker in range(n_walkers):
        x = np.empty(n_steps)
        y = np.empty(n_steps)
        here = np.zeros(2)
        t = 0
        while t < n_steps:
            rest = int(np.ceil(10.0 * rng.uniform() ** (-1.0 / mu)))
            x[t : t + rest], y[t : t + rest] = here
            t += rest
            angle = rng.uniform(0, 2 * np.pi)
            here = here + 2.0 * np.array([np.cos(angle), np.sin(angle)])
        xs.append(x)
        ys.append(y)
        ids.append(np.full(n_steps, walker))
    return _table(np.concatenate(xs), np.concatenate(ys), np.concatenate(ids))


def test_straight_line_residences_are_exact():
    table = _table(np.arange(20.0), np.zeros(20), np.zeros(20, int), dt=0.5)
    exits = exit_times(table, radius=2.5)
    # the first sample farther than 2.5 from a start is 3 samples (1.5 time units) on
    assert exits["duration"].tolist() == [1.5] * 6 + [0.5]
    assert exits["censored"].tolist() == [False] * 6 + [True]
    assert exits["start"].tolist() == [0.0, 1.5, 3.0, 4.5, 6.0, 7.5, 9.0]


def test_a_walker_that_never_leaves_is_one_censored_residence():
    table = _table(np.zeros(50), np.zeros(50), np.zeros(50, int))
    exits = exit_times(table, radius=1.0)
    assert len(exits) == 1 and exits["censored"].all() and exits["duration"].iat[0] == 49.0


@pytest.mark.parametrize("mu", [0.7, 1.5])
def test_tail_exponent_of_a_trap_walker(mu):
    exits = exit_times(_trap_walker(mu, n_walkers=40, n_steps=20_000, seed=7), radius=1.0)
    fit = tail_exponent(exits, t_min=20.0, n_boot=100, seed=1)
    assert fit.n_exits > 300
    assert abs(fit.mu - mu) < max(3 * fit.error, 0.05 * mu)
    assert 0 < fit.error < 0.15 * mu


def test_tail_exponent_reads_any_subset_of_the_exits():
    exits = exit_times(_trap_walker(1.2, n_walkers=10, n_steps=5000, seed=3), radius=1.0)
    subset = exits[exits["particle"] % 2 == 0]
    assert tail_exponent(subset, t_min=20.0).n_exits == int(
        ((subset["duration"] > 20) & ~subset["censored"]).sum()
    )


def test_bad_arguments_are_named():
    table = _table(np.arange(10.0), np.zeros(10), np.zeros(10, int))
    with pytest.raises(InputError, match="radius must be > 0"):
        exit_times(table, radius=-1.0)
    with pytest.raises(InputError, match="'x'"):
        exit_times(table.drop(columns="x"), radius=1.0)
    exits = exit_times(table, radius=2.5)
    with pytest.raises(InputError, match="longer than t_min"):
        tail_exponent(exits, t_min=100.0)
    with pytest.raises(InputError, match="t_min must be > 0"):
        tail_exponent(exits, t_min=0.0)
    with pytest.raises(InputError, match="lacks column"):
        tail_exponent(exits.drop(columns="censored"), t_min=1.0)
