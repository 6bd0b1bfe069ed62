"""Warm-up imported by the forkserver of :func:`tracking.detect.locate_frames`.

Importing it compiles trackpy's numba refinement and our kernels once in the server, so
the worker processes forked from it start ready (no per-worker compile time).
"""

import numpy as np
from rollers.tracking.detect import locate

_frame = np.zeros((32, 32), np.uint16)
_frame[14:19, 14:19] = 100
locate(_frame, 5, engine="fast")
