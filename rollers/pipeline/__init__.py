"""From movies to the paper's figures: cached stages (track, segment, analyse, compare, report).

:func:`run_experiment` is the function behind ``rollers run``; :mod:`.cache` holds the
content-keyed, kill-safe stage cache and :mod:`.stages` the thin adapters that call the
tracking, lattice, analysis and simulate packages.
"""

from rollers.pipeline.cache import StageCache, StageResult, StageSpec, fingerprint
from rollers.pipeline.runner import RunResult, run_experiment

__all__ = [
    "RunResult",
    "StageCache",
    "StageResult",
    "StageSpec",
    "fingerprint",
    "run_experiment",
]
