"""Simulation of rollers among posts (paper eqs. 1-2) and synthetic movies.

``simulate(SimParams(...))`` returns a trajectory table; ``simulate_trajectories`` runs
given start states on a given :class:`rollers.lattice.Lattice`. Two engines: "fast" (exact
free flight + adaptive Dormand-Prince with event location at disc boundaries) and
"reference" (the paper's forward Euler with its adaptive step).

The names below are imported on first use, so that ``rollers.simulate.params`` (the
command line's defaults) does not load numba.
"""

from typing import TYPE_CHECKING

from rollers.core.lazy import lazy_exports

if TYPE_CHECKING:
    from rollers.simulate.multitau import TimeAveragedMSD
    from rollers.simulate.params import ENGINES, SimParams
    from rollers.simulate.run import (
        Ensemble,
        Trajectories,
        initial_states,
        realization_setup,
        simulate,
        simulate_ensemble,
        simulate_trajectories,
        to_physical_units,
    )

__all__ = [
    "ENGINES",
    "Ensemble",
    "SimParams",
    "TimeAveragedMSD",
    "Trajectories",
    "initial_states",
    "realization_setup",
    "simulate",
    "simulate_ensemble",
    "simulate_trajectories",
    "to_physical_units",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "ENGINES": "params",
        "Ensemble": "run",
        "SimParams": "params",
        "TimeAveragedMSD": "multitau",
        "Trajectories": "run",
        "initial_states": "run",
        "realization_setup": "run",
        "simulate": "run",
        "simulate_ensemble": "run",
        "simulate_trajectories": "run",
        "to_physical_units": "run",
    },
)
