"""Preload of the detection forkserver (never imported otherwise).

Ties the forkserver to the process that started it (it dies with it, ``kill -9``
included) before anything slow, then compiles the kernels once so the workers forked from
it start ready. :mod:`rollers.tracking.detect` imports :mod:`rollers.tracking._worker`,
never this module, so importing detect here makes no cycle.
"""

from rollers.tracking._worker import die_with_parent


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels of the fast engine."""
    import numpy as np
    from rollers.tracking.detect import locate  # after die_with_parent: a slow import

    frame = np.zeros((32, 32), np.uint16)
    frame[14:19, 14:19] = 100
    locate(frame, 5, engine="fast")


die_with_parent()
warm_up()
