"""Preload of the detection forkserver (never imported otherwise).

Ties the forkserver to the process that started it (it dies with it, ``kill -9``
included), then compiles the kernels once so the workers forked from it start ready.
"""

from rollers.tracking._worker import die_with_parent, warm_up

die_with_parent()
warm_up()
