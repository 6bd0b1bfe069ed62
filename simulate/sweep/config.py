"""Sweep configurations: a TOML file expanded into tasks with stable ids.

A sweep is a grid of simulation parameters (density, ``B l/v0``, hard core ``b``, noise,
seeds) run as independent tasks; see :func:`load_config` for the file format. Each task's
id is a hash of what it computes (task function + parameters), so a result file named by
the id can be recognised as finished by any later run of the same, or a grown, config.
"""

from __future__ import annotations

import hashlib
import importlib
import itertools
import json
import math
import os
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rollers.core import InputError

DEFAULT_TASK = "rollers.simulate.sweep.tasks:simulate_and_analyse"
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9_.-]+$")
_TOP_LEVEL_KEYS = ("sweep", "params", "grid")
_SWEEP_KEYS = ("name", "task", "description")

TaskFunction = Callable[[dict[str, Any]], Any]


@dataclass(frozen=True)
class SweepTask:
    """One point of a sweep: the parameters handed to the task function and its id."""

    task_id: str
    params: dict[str, Any]


@dataclass(frozen=True)
class SweepConfig:
    """A parsed sweep configuration.

    Attributes
    ----------
    name : str
        Name of the sweep (used for the manifest and the reference-curve file).
    task : str
        Dotted path ``"package.module:function"`` of the task function.
    params : dict
        Parameters shared by every task.
    grids : list of dict
        Each a mapping ``key -> list of values``; a grid's tasks are the cartesian
        product of its lists, and the sweep is the union over grids.
    description : str
        Free text (what the sweep reproduces).
    source : str or None
        Path of the TOML file, if read from one.
    text : str or None
        The TOML text itself, kept so that results can carry their exact config.
    """

    name: str
    task: str = DEFAULT_TASK
    params: dict[str, Any] = field(default_factory=dict)
    grids: list[dict[str, list[Any]]] = field(default_factory=list)
    description: str = ""
    source: str | None = None
    text: str | None = None

    def tasks(self) -> list[SweepTask]:
        """Expand the grids into tasks (see :func:`expand_tasks`)."""
        return expand_tasks(self)


def load_config(config: str | os.PathLike[str] | Mapping[str, Any] | SweepConfig) -> SweepConfig:
    """Read a sweep configuration from a TOML file, a mapping, or pass one through.

    The TOML layout::

        [sweep]
        name = "fig3"                  # letters, digits, "_", "-", "."
        task = "rollers.simulate.sweep.tasks:simulate_and_analyse"   # optional (the default)
        description = "Fig. 3: B l/v0 = 100 around rho pi l^2 = 1.17"

        [params]                       # shared by every task; nested tables allowed
        B = 100.0
        t_max = 1.0e4

        [grid]                         # lists; tasks = cartesian product
        rho_pi_l2 = [1.05, 1.17, 1.30]
        seed = [0, 1, 2]

    ``[[grid]]`` (an array of tables) gives several products whose union is the sweep,
    e.g. more seeds at the densities that need them.

    Raises
    ------
    InputError
        Naming the file and key when the file is unreadable or the layout is wrong.
    """
    if isinstance(config, SweepConfig):
        return config
    if isinstance(config, Mapping):
        return _parse(dict(config), source=None, text=None)
    path = Path(config)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such sweep config file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read sweep config ({error})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"{path}: not valid TOML ({error})") from None
    try:
        return _parse(data, source=str(path), text=text)
    except InputError as error:
        raise InputError(f"{path}: {error}") from None


def _parse(data: dict[str, Any], *, source: str | None, text: str | None) -> SweepConfig:
    unknown = sorted(set(data) - set(_TOP_LEVEL_KEYS))
    if unknown:
        raise InputError(f"unknown table(s) {unknown}; expected only {list(_TOP_LEVEL_KEYS)}")
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        raise InputError("missing [sweep] table with at least name = '...'")
    unknown = sorted(set(sweep) - set(_SWEEP_KEYS))
    if unknown:
        raise InputError(f"unknown key(s) sweep.{unknown}; expected {list(_SWEEP_KEYS)}")
    name = sweep.get("name")
    if not isinstance(name, str) or not _NAME_PATTERN.match(name):
        raise InputError(f"sweep.name must be a word of [A-Za-z0-9_.-], got {name!r}")
    task = sweep.get("task", DEFAULT_TASK)
    if not isinstance(task, str) or ":" not in task:
        raise InputError(f"sweep.task must be 'package.module:function', got {task!r}")
    params = data.get("params", {})
    if not isinstance(params, dict):
        raise InputError(f"[params] must be a table, got {type(params).__name__}")
    grids = _parse_grids(data.get("grid", {}), params)
    description = str(sweep.get("description", ""))
    return SweepConfig(name, task, params, grids, description, source, text)


def _parse_grids(raw: Any, params: Mapping[str, Any]) -> list[dict[str, list[Any]]]:
    blocks = raw if isinstance(raw, list) else [raw]
    grids = []
    for index, block in enumerate(blocks):
        where = "grid" if not isinstance(raw, list) else f"grid[{index}]"
        if not isinstance(block, dict):
            raise InputError(f"[{where}] must be a table of lists, got {type(block).__name__}")
        grid = {}
        for key, values in block.items():
            if key in params:
                raise InputError(f"{where}.{key} is also set in [params]; set it in one place")
            if not isinstance(values, list) or not values:
                raise InputError(f"{where}.{key} must be a non-empty list, got {values!r}")
            for value in values:
                _check_scalar(f"{where}.{key}", value)
            grid[key] = list(values)
        grids.append(grid)
    return grids


def _check_scalar(where: str, value: Any) -> None:
    if isinstance(value, bool | int | str):
        return
    if isinstance(value, float) and math.isfinite(value):
        return
    raise InputError(f"{where} values must be finite numbers, booleans or strings, got {value!r}")


def expand_tasks(config: SweepConfig) -> list[SweepTask]:
    """Expand a configuration into its tasks, in grid order, without duplicates.

    Each task's parameters are ``config.params`` updated with one grid point. Two grid
    points giving the same parameters (overlapping ``[[grid]]`` blocks) are one task.

    Returns
    -------
    list of SweepTask
        With ids from :func:`task_id`.
    """
    tasks: dict[str, SweepTask] = {}
    for grid in config.grids or [{}]:
        keys = list(grid)
        for values in itertools.product(*(grid[key] for key in keys)):
            params = {**config.params, **dict(zip(keys, values, strict=True))}
            identifier = task_id(config.task, params)
            tasks.setdefault(identifier, SweepTask(identifier, params))
    return list(tasks.values())


def task_id(task: str, params: Mapping[str, Any]) -> str:
    """Stable id of a task: 16 hex digits of the SHA-256 of its canonical description.

    The description is the task function's dotted path and the parameters as JSON with
    sorted keys; integers are hashed as floats so that ``B = 100`` and ``B = 100.0`` in a
    TOML file name the same computation.
    """
    canonical = json.dumps(
        {"task": task, "params": _canonical(params)}, sort_keys=True, separators=(",", ":")
    )
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def _canonical(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int | float):
        return float(value)
    raise InputError(f"sweep parameter value {value!r} is not a number, boolean or string")


def resolve_task(task: str | TaskFunction) -> TaskFunction:
    """Import the task function named ``"package.module:function"`` (or pass a callable).

    Raises
    ------
    InputError
        If the module cannot be imported or has no such callable.
    """
    if callable(task):
        return task
    module_name, _, function_name = str(task).partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise InputError(f"sweep.task: cannot import module {module_name!r} ({error})") from None
    function = getattr(module, function_name, None)
    if not callable(function):
        raise InputError(f"sweep.task: module {module_name!r} has no function {function_name!r}")
    return function
