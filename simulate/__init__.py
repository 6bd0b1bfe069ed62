"""Simulation of rollers among posts (paper eqs. 1-2) and synthetic movies.

``simulate(SimParams(...))`` returns a trajectory table; ``simulate_trajectories`` runs
given start states on a given :class:`lattice.Lattice`. Two engines: "fast" (exact free
flight + adaptive Dormand-Prince with event location at disc boundaries) and "reference"
(the paper's forward Euler with its adaptive step).
"""

from rollers.simulate.params import SimParams
from rollers.simulate.run import (
    ENGINES,
    Trajectories,
    initial_states,
    realization_setup,
    simulate,
    simulate_trajectories,
    to_physical_units,
)

__all__ = [
    "ENGINES",
    "SimParams",
    "Trajectories",
    "initial_states",
    "realization_setup",
    "simulate",
    "simulate_trajectories",
    "to_physical_units",
]
