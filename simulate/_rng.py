"""Per-particle random streams inside numba kernels (splitmix64 + Box-Muller).

numba's ``np.random`` keeps one state per thread, so results would depend on which thread
ran which particle. Each particle therefore carries its own 64-bit counter-based stream
(splitmix64, Steele et al. 2014), seeded from a :class:`numpy.random.SeedSequence`:
results are identical whatever the number of threads.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53


@numba.njit(cache=True, nogil=True)
def uniform01(state: np.ndarray) -> float:
    """Next double in (0, 1) from the splitmix64 stream ``state[0]`` (updated in place)."""
    state[0] += _GOLDEN
    z = state[0]
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return (float(z >> _S11) + 0.5) * _INV53


@numba.njit(cache=True, nogil=True)
def standard_normal(state: np.ndarray) -> float:
    """A standard Gaussian draw (Box-Muller; the second variate is discarded)."""
    u1 = uniform01(state)
    u2 = uniform01(state)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
