"""The obstacle set: the Lattice value, random generation, neighbour queries,
segmentation of post images and void percolation.

Bottom of the dependency graph: imports nothing of the toolkit but ``rollers.core``.
"""

from rollers.lattice.core import Lattice, load_lattice, save_lattice
from rollers.lattice.generate import poisson_lattice, poisson_lattice_reduced
from rollers.lattice.neighbors import CellList
from rollers.lattice.percolation import (
    MERTENS_MOORE_PHI_C,
    critical_density,
    largest_free_cluster_fraction,
    percolates,
    percolation_sweep,
    threshold_samples,
    voronoi_network,
    wrapping_radii,
    wrapping_radius,
)
from rollers.lattice.segmentation import (
    Segmentation,
    background_from_frames,
    corrected_rho_pi_b2,
    hidden_fraction,
    plot_overlay,
    segment_posts,
)

__all__ = [
    "MERTENS_MOORE_PHI_C",
    "CellList",
    "Lattice",
    "Segmentation",
    "background_from_frames",
    "corrected_rho_pi_b2",
    "critical_density",
    "hidden_fraction",
    "largest_free_cluster_fraction",
    "load_lattice",
    "percolates",
    "percolation_sweep",
    "plot_overlay",
    "poisson_lattice",
    "poisson_lattice_reduced",
    "save_lattice",
    "segment_posts",
    "threshold_samples",
    "voronoi_network",
    "wrapping_radii",
    "wrapping_radius",
]
