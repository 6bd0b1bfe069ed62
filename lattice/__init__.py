"""The obstacle set: the Lattice value, random generation, neighbour queries,
segmentation of post images and void percolation.

Bottom of the dependency graph: imports nothing of the toolkit but ``rollers_core``.
"""

from lattice.core import Lattice, load_lattice, save_lattice

__all__ = ["Lattice", "load_lattice", "save_lattice"]
