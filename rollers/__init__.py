"""The roller toolkit: track Quincke rollers, segment post lattices, simulate the model of
Morin et al. and compute the paper's statistics.

Subpackages: :mod:`rollers.analysis` (the trajectory table and every statistic),
:mod:`rollers.lattice` (the obstacle set and post segmentation), :mod:`rollers.simulate`
(the model, sweeps, reference curves, synthetic movies), :mod:`rollers.tracking` (movies,
detection, linking); :mod:`rollers.core` is the plumbing they share. This module imports
none of them, so ``import rollers.analysis`` costs only what analysis needs.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rollers")
except PackageNotFoundError:  # running from a checkout that was never installed
    __version__ = "0+unknown"
