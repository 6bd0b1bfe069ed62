"""Set-up of the detection worker processes of :func:`tracking.detect.locate_frames`.

:mod:`tracking._forkserver` (the forkserver's preload) ties the forkserver's life to the
process that started it and compiles the kernels once, so the workers forked from it start
ready; :func:`init_worker` ties each worker to the forkserver. On Linux the tie is
``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the child when its parent dies,
whatever killed the parent (``kill -9`` included); elsewhere a watchdog thread exits the
process once its parent is gone. Chain: main process -> forkserver -> workers.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """End this process when its parent process ends (any signal, any exit)."""
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
                if os.getppid() != parent:  # the parent died before the prctl took effect
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass
    _start_watchdog(parent)


def _start_watchdog(parent: int, interval_s: float = 1.0) -> None:
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(interval_s)
        os._exit(1)

    threading.Thread(target=watch, name="rollers-parent-watchdog", daemon=True).start()


def init_worker() -> None:
    """Initializer of every detection worker: one OpenCV thread, die with the parent."""
    import cv2

    cv2.setNumThreads(1)
    die_with_parent()
