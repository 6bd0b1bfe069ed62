"""The obstacle set: the Lattice value, random generation, neighbour queries,
segmentation of post images and void percolation.

Bottom of the dependency graph: imports nothing of the toolkit but ``rollers_core``.
"""

from lattice.core import Lattice, load_lattice, save_lattice
from lattice.generate import poisson_lattice, poisson_lattice_reduced
from lattice.neighbors import CellList

__all__ = [
    "CellList",
    "Lattice",
    "load_lattice",
    "poisson_lattice",
    "poisson_lattice_reduced",
    "save_lattice",
]
