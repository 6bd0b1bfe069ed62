"""Run a sweep's tasks on Dask, one atomically written result file per task, resumably.

The client (this process) expands the config, skips every task whose result file is
already complete, submits the rest to a Dask cluster and writes each result as it comes
back. Writing on the client rather than on the workers means a remote scheduler needs no
shared file system, and only one process ever writes into the output folder (guarded by a
lock file), so an interrupted sweep leaves only complete files behind and a restart
computes exactly the missing tasks.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from rollers.simulate.sweep.config import (
    SweepConfig,
    SweepTask,
    TaskFunction,
    expand_tasks,
    load_config,
    resolve_task,
)
from rollers.simulate.sweep.results import is_finished, result_path, write_result
from tqdm.auto import tqdm

from rollers.core import InputError, check_output_path, folder_lock
from rollers.core.jsonio import write_json

LOCK_NAME = ".sweep.lock"
JOURNAL_NAME = "journal.log"
DEFAULT_WORKERS = 2


@dataclass
class SweepReport:
    """What a call of :func:`run_sweep` did.

    Attributes
    ----------
    name : str
        The sweep's name.
    out_dir : Path
        Its output folder.
    task_ids : list of str
        Every task of the config, in grid order.
    n_skipped : int
        Tasks already finished before this call (not recomputed).
    n_run : int
        Tasks computed and written by this call.
    failed : dict
        ``task_id -> error message`` of tasks that raised; rerun the sweep to retry them.
    wall_time_s : float
        Duration of the call.
    """

    name: str
    out_dir: Path
    task_ids: list[str]
    n_skipped: int = 0
    n_run: int = 0
    failed: dict[str, str] = field(default_factory=dict)
    wall_time_s: float = 0.0

    @property
    def complete(self) -> bool:
        """True when every task of the config has its result file."""
        return self.n_skipped + self.n_run == len(self.task_ids)


def run_sweep(
    config: str | os.PathLike[str] | Mapping[str, Any] | SweepConfig,
    out_dir: str | os.PathLike[str],
    scheduler: str | None = None,
    *,
    n_workers: int = DEFAULT_WORKERS,
    task: str | TaskFunction | None = None,
    progress: bool = True,
) -> SweepReport:
    """Run (or resume) a sweep: every unfinished task of ``config`` on Dask.

    Parameters
    ----------
    config : path, mapping or SweepConfig
        The sweep (see :func:`simulate.sweep.load_config` for the TOML layout).
    out_dir : path-like
        Folder of the result files ``<task_id>.parquet``; created if missing. Finished
        tasks found there are skipped, damaged files are moved aside and recomputed.
    scheduler : str, optional
        Address of a running Dask scheduler (e.g. ``"tcp://127.0.0.1:8786"``). Its
        workers must be able to import the task function. Default: a
        :class:`distributed.LocalCluster` on this machine, started and stopped here.
    n_workers : int
        Worker processes of the local cluster (one thread each); ignored with
        ``scheduler``.
    task : str or callable, optional
        Overrides the config's task function (a dotted path ``"module:function"`` or a
        picklable callable). The task ids are computed with its name.
    progress : bool
        Show a progress bar over tasks.

    Returns
    -------
    SweepReport
        Counts of skipped, run and failed tasks.

    Raises
    ------
    InputError
        For a bad config, a folder locked by another running sweep, or an unreachable
        scheduler.
    """
    started = time.perf_counter()
    cfg = load_config(config)
    if task is not None:
        cfg = SweepConfig(**{**cfg.__dict__, "task": _task_name(task)})
    function = resolve_task(task if task is not None else cfg.task)
    tasks = expand_tasks(cfg)
    _validate_params(function, tasks)
    if scheduler is None and (isinstance(n_workers, bool) or int(n_workers) < 1):
        raise InputError(f"n_workers must be >= 1, got {n_workers}")
    folder = check_output_path(out_dir, folder=True, what="--out")
    folder.mkdir(parents=True, exist_ok=True)
    report = SweepReport(cfg.name, folder, [t.task_id for t in tasks])
    with folder_lock(folder, what="sweep", name=LOCK_NAME):
        _remove_partial_files(folder)
        _write_manifest(folder, cfg, tasks)
        pending = _pending_tasks(folder, tasks)
        report.n_skipped = len(tasks) - len(pending)
        if pending:
            _run_pending(cfg, function, pending, folder, scheduler, n_workers, progress, report)
    report.wall_time_s = time.perf_counter() - started
    return report


def _run_pending(
    cfg: SweepConfig,
    function: TaskFunction,
    pending: list[SweepTask],
    folder: Path,
    scheduler: str | None,
    n_workers: int,
    progress: bool,
    report: SweepReport,
) -> None:
    from distributed import as_completed

    bar = tqdm(
        total=len(report.task_ids),
        initial=report.n_skipped,
        desc=f"sweep {cfg.name}",
        unit="task",
        disable=not progress,
    )
    with _dask_client(scheduler, n_workers) as client, bar:
        # Keys derived from the task id: two clients of one scheduler share a computation.
        futures = {
            client.submit(
                _execute_task, function, dict(task.params), key=f"sweep-{task.task_id}"
            ): task
            for task in pending
        }
        for future in as_completed(futures):
            task = futures.pop(future)
            try:
                curves, summary, wall_time_s = future.result()
            except Exception as error:  # a failing task must not stop the others
                report.failed[task.task_id] = f"{type(error).__name__}: {error}"
                bar.set_postfix(failed=len(report.failed))
                continue
            finally:
                future.release()
            _store(folder, cfg.task, task, curves, summary, wall_time_s)
            report.n_run += 1
            bar.update(1)


def _execute_task(
    function: TaskFunction, params: dict[str, Any]
) -> tuple[pd.DataFrame, dict[str, Any], float]:
    """Run one task on a worker; return its curves, summary and wall time."""
    started = time.perf_counter()
    output = function(params)
    curves, summary = _unpack(output)
    return curves, summary, time.perf_counter() - started


def _unpack(output: Any) -> tuple[pd.DataFrame, dict[str, Any]]:
    # A task returns (curves, summary) or a bare curve table with its summary in attrs.
    if isinstance(output, tuple) and len(output) == 2:
        curves, summary = output
    elif isinstance(output, pd.DataFrame):
        curves, summary = output, dict(output.attrs.get("summary", {}))
    else:
        raise TypeError(
            f"a sweep task must return (curves DataFrame, summary dict), got {type(output)}"
        )
    return curves, dict(summary)


def _store(
    folder: Path,
    task_name: str,
    task: SweepTask,
    curves: pd.DataFrame,
    summary: dict[str, Any],
    wall_time_s: float,
) -> None:
    write_result(
        result_path(folder, task.task_id),
        task_id=task.task_id,
        task=task_name,
        params=task.params,
        curves=curves,
        summary=summary,
        wall_time_s=wall_time_s,
    )
    # The journal is an audit trail (one line per written result), never read to resume.
    with open(folder / JOURNAL_NAME, "a", encoding="utf-8") as journal:
        journal.write(
            f"{time.strftime('%Y-%m-%dT%H:%M:%S')} wrote {task.task_id} {wall_time_s:.3f}s\n"
        )


@contextlib.contextmanager
def _dask_client(scheduler: str | None, n_workers: int) -> Iterator[Any]:
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as error:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({error})") from None
        try:
            yield client
        finally:
            client.close()
        return
    if int(n_workers) < 1:
        raise InputError(f"n_workers must be >= 1, got {n_workers}")
    # One thread per process: the tasks are pure-Python/numba loops holding the GIL.
    with (
        LocalCluster(
            n_workers=int(n_workers),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            # Any free port: None still asks for 8787, and another cluster on the
            # machine holding it made distributed warn and leak a socket.
            dashboard_address=":0",
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _validate_params(function: TaskFunction, tasks: list[SweepTask]) -> None:
    # Fail before starting a cluster when a task's parameters are wrong.
    validate: Callable[[dict[str, Any]], None] | None = getattr(function, "validate_params", None)
    if validate is None:
        return
    for task in tasks:
        try:
            validate(dict(task.params))
        except InputError as error:
            raise InputError(f"task {task.task_id} {_short(task.params)}: {error}") from None


def _short(params: Mapping[str, Any]) -> str:
    return "(" + ", ".join(f"{k}={v}" for k, v in params.items() if not isinstance(v, dict)) + ")"


def _pending_tasks(folder: Path, tasks: list[SweepTask]) -> list[SweepTask]:
    pending = []
    for task in tasks:
        path = result_path(folder, task.task_id)
        if is_finished(path, task.task_id):
            continue
        if path.exists():
            # Damaged after it was written (atomic writes never leave such a file).
            path.replace(path.with_name(path.name + ".damaged"))
        pending.append(task)
    return pending


def _remove_partial_files(folder: Path) -> None:
    # Temporary files of atomic writes interrupted by SIGKILL (safe: we hold the lock).
    for partial in folder.glob(".*.part.*"):
        with contextlib.suppress(FileNotFoundError):
            partial.unlink()


def _write_manifest(folder: Path, cfg: SweepConfig, tasks: list[SweepTask]) -> None:
    manifest = {
        "name": cfg.name,
        "task": cfg.task,
        "description": cfg.description,
        "config_source": cfg.source,
        "config_text": cfg.text,
        "tasks": [{"task_id": t.task_id, "params": t.params} for t in tasks],
    }
    write_json(folder / f"sweep-{cfg.name}.json", manifest)


def _task_name(task: str | TaskFunction) -> str:
    if isinstance(task, str):
        return task
    return f"{task.__module__}:{task.__qualname__}"
