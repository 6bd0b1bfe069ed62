"""Parameter sweeps of the simulation on Dask, with resumable one-file-per-task results.

A sweep (paper Figs. 3-5: MSD and alpha(t) over densities, ``B l/v0`` and hard cores) is a
TOML grid of parameters (:func:`load_config`) expanded into tasks with stable ids
(:func:`expand_tasks`), run by :func:`run_sweep` on a local Dask cluster or an existing
scheduler, one atomically written Parquet file per task (:mod:`simulate.sweep.results`).
"""

from rollers.simulate.sweep.config import (
    DEFAULT_TASK,
    SweepConfig,
    SweepTask,
    expand_tasks,
    load_config,
    resolve_task,
    task_id,
)
from rollers.simulate.sweep.results import (
    collect_results,
    is_finished,
    read_result,
    read_result_meta,
    result_path,
    write_result,
)
from rollers.simulate.sweep.runner import SweepReport, run_sweep

__all__ = [
    "DEFAULT_TASK",
    "SweepConfig",
    "SweepReport",
    "SweepTask",
    "collect_results",
    "expand_tasks",
    "is_finished",
    "load_config",
    "read_result",
    "read_result_meta",
    "resolve_task",
    "result_path",
    "run_sweep",
    "task_id",
    "write_result",
]
