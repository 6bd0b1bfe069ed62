"""Task functions of sweeps: simulate at one parameter point, then analyse.

A task function takes the task's parameter dict and returns ``(curves, summary)``: a table
of curves against time ``t`` and a dict of scalars (see :mod:`simulate.sweep.results`).
The default, :func:`simulate_and_analyse`, runs the model of paper eqs. 1-2 through
:func:`simulate.simulate` and measures the MSD and its local exponent alpha(t) of paper
Figs. 3-5 through the :mod:`analysis` package, so that simulated reference curves and
experiments go through the same analysis code.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from rollers.simulate.sweep.studies import ESTIMATOR as _ESTIMATOR

from rollers.core import InputError

ANALYSIS_KEY = "analysis"
ENGINE_KEY = "engine"
DEFAULT_BLOCKS = 8
#: Column telling the two MSD estimators apart when the engine also accumulated the
#: time-origin-averaged MSD (``msd_dt`` set): 0 from the origin, 1 over time origins
#: (numeric, as sweep result columns must be).
ESTIMATOR = _ESTIMATOR


def simulate_and_analyse(params: Mapping[str, Any]) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Simulate one parameter point and return its MSD and alpha(t) (paper Figs. 3-5).

    Parameters
    ----------
    params : mapping
        The fields of :class:`simulate.SimParams` (``B``, ``rho_pi_l2``, ``b``, ``B_hc``,
        ``D``, ``box``, ``n_particles``, ``n_realizations``, ``t_max``, ``dt_out``,
        ``points_per_decade``, ``placement``, ``seed``...; giving ``points_per_decade``
        without ``dt_out`` means log sampling, as TOML has no null), plus optionally ``engine``
        (default ``"fast"``) and an ``analysis`` table of options for
        :func:`analyse_table` (``n_blocks``).

    Returns
    -------
    curves : DataFrame
        ``t``, ``msd``, ``msd_sem``, ``alpha``, ``alpha_sem``, ``n`` (see
        :func:`analyse_table`), in reduced units (length l, time l/v0). With ``msd_dt``
        set, the curves of both estimators, told apart by the column :data:`ESTIMATOR`
        (0: from the origin; 1: over time origins, :func:`analyse_time_average`).
    summary : dict
        Sizes, late-time alpha and MSD, and the simulation's wall and CPU times
        (``simulation_s``, ``simulation_cpu_s``).
    """
    import time

    from rollers.simulate import simulate_ensemble

    sim_params, engine, options = _split_params(params)
    started, started_cpu = time.perf_counter(), time.process_time()
    # One numba thread: the sweep parallelises over tasks (one per worker process).
    ensemble = simulate_ensemble(sim_params, engine=engine, progress=False, threads=1)
    simulation_s = time.perf_counter() - started
    # CPU time of this worker: on a shared machine the wall time also counts the waits
    simulation_cpu_s = time.process_time() - started_cpu
    curves, summary = analyse_table(ensemble.table, **options)
    if ensemble.msd is not None:
        averaged, averaged_summary = analyse_time_average(ensemble.msd, **options)
        curves = pd.concat(
            [curves.assign(**{ESTIMATOR: 0}), averaged.assign(**{ESTIMATOR: 1})],
            ignore_index=True,
        )
        summary["alpha_last_time_average"] = averaged_summary["alpha_last"]
        summary["msd_last_time_average"] = averaged_summary["msd_last"]
    summary["simulation_s"] = simulation_s
    summary["simulation_cpu_s"] = simulation_cpu_s
    summary["engine"] = engine
    return curves, summary


def _validate(params: Mapping[str, Any]) -> None:
    from rollers.simulate.run import check_memory

    sim_params, _, _ = _split_params(params)
    # The machine of the sweep's client: the local cluster's, and usually the workers' too.
    check_memory(sim_params)


simulate_and_analyse.validate_params = _validate  # type: ignore[attr-defined]


def _split_params(params: Mapping[str, Any]) -> tuple[Any, str, dict[str, Any]]:
    from rollers.simulate import SimParams
    from rollers.simulate.params import ENGINES

    values = dict(params)
    engine = values.pop(ENGINE_KEY, "fast")
    if engine not in ENGINES:
        raise InputError(f"{ENGINE_KEY} must be one of {list(ENGINES)}, got {engine!r}")
    options = values.pop(ANALYSIS_KEY, {})
    if not isinstance(options, Mapping):
        raise InputError(f"params.{ANALYSIS_KEY} must be a table, got {options!r}")
    unknown_options = sorted(set(options) - {"n_blocks"})
    if unknown_options:
        raise InputError(f"unknown analysis option(s) {unknown_options}; expected ['n_blocks']")
    n_blocks = options.get("n_blocks", DEFAULT_BLOCKS)
    if isinstance(n_blocks, bool) or not isinstance(n_blocks, int) or n_blocks < 1:
        raise InputError(f"{ANALYSIS_KEY}.n_blocks must be an integer >= 1, got {n_blocks!r}")
    if "points_per_decade" in values and "dt_out" not in values:
        values["dt_out"] = None  # TOML has no null: log sampling implies no uniform step
    fields = {f.name for f in dataclasses.fields(SimParams)}
    unknown = sorted(set(values) - fields)
    if unknown:
        raise InputError(
            f"unknown simulation parameter(s) {unknown}; expected some of {sorted(fields)} "
            f"or '{ENGINE_KEY}', '{ANALYSIS_KEY}'"
        )
    try:
        sim_params = SimParams(**values)
    except TypeError as error:
        raise InputError(f"simulation parameters: {error}") from None
    return sim_params, engine, dict(options)


def analyse_table(
    table: pd.DataFrame, *, n_blocks: int = DEFAULT_BLOCKS
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """MSD from the origin and its local exponent, with jackknife errors (paper Figs. 3-5).

    The particles are split into blocks: the disorder realisations when there are at
    least two (independent samples of the lattice), otherwise ``n_blocks`` groups of
    particles of the one lattice (errors then ignore the lattice-to-lattice spread, and
    the summary says so). The MSD is the particle average of |r(t) - r(0)|^2
    (:func:`analysis.msd_from_origin`, the estimator of log-sampled simulations);
    alpha(t) = d log MSD / d log t is :func:`analysis.local_exponent` of it. Errors are
    leave-one-block-out jackknife standard errors.

    Parameters
    ----------
    table : DataFrame
        A trajectory table (log-sampled or uniform, with ``t``).
    n_blocks : int
        Number of particle blocks when the table has one realisation.

    Returns
    -------
    curves : DataFrame
        ``t`` (> 0), ``msd``, ``msd_sem``, ``alpha``, ``alpha_sem``, ``n`` (particles).
    summary : dict
        ``n_particles``, ``n_realizations``, ``n_blocks``, ``error_blocks``,
        ``t_last``, ``msd_last``, ``alpha_last`` (mean alpha over the last decade).
    """
    from rollers.analysis import msd_from_origin

    labels, kind = _block_labels(table, n_blocks)
    times, sums, counts = None, [], []
    for label in np.unique(labels):
        block = table.loc[labels == label]
        block.attrs = dict(table.attrs)
        msd = msd_from_origin(block)
        msd = msd[msd["t"] > 0]
        if times is None:
            times = msd["t"].to_numpy(dtype=float)
        elif len(msd) != len(times) or not np.allclose(msd["t"], times, rtol=1e-9):
            raise InputError("sweep analysis: the blocks of particles are sampled at different t")
        sums.append(msd["msd"].to_numpy(dtype=float) * msd["n"].to_numpy(dtype=float))
        counts.append(msd["n"].to_numpy(dtype=float))
    curves = _block_curves(times, np.array(sums), np.array(counts))
    return curves, _summary(table, curves, len(sums), kind)


def analyse_time_average(
    msd: Any, *, n_blocks: int = DEFAULT_BLOCKS
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The engine's time-origin-averaged MSD and its local exponent, with jackknife errors.

    Each roller's average over time origins (:class:`simulate.multitau.TimeAveragedMSD`)
    is one sample; the blocks of the jackknife are the disorder realisations when there
    are at least two, otherwise ``n_blocks`` groups of rollers (as :func:`analyse_table`).

    Returns
    -------
    curves : DataFrame
        ``t`` (the lags), ``msd``, ``msd_sem``, ``alpha``, ``alpha_sem``, ``n`` (rollers).
    summary : dict
        ``n_blocks``, ``error_blocks``, ``t_last``, ``msd_last``, ``alpha_last`` (mean
        alpha over the last decade of lags).
    """

    per_particle = msd.per_particle()
    groups = np.asarray(msd.groups)
    if len(np.unique(groups)) >= 2:
        labels, kind = groups, "realizations"
    else:
        labels = np.arange(len(groups)) % max(1, min(int(n_blocks), len(groups)))
        kind = "particles"
    blocks = np.unique(labels)
    sums = np.array([per_particle[labels == b].sum(axis=0) for b in blocks])
    counts = np.array([np.full(len(msd.lag), float((labels == b).sum())) for b in blocks])
    times = np.asarray(msd.lag, dtype=float)
    curves = _block_curves(times, sums, counts)
    alpha, msd_mean = curves["alpha"].to_numpy(), curves["msd"].to_numpy()
    late = alpha[times >= times[-1] / 10]
    late = late[np.isfinite(late)]
    summary = {
        "n_blocks": len(blocks),
        "error_blocks": kind,
        "t_last": float(times[-1]),
        "msd_last": float(msd_mean[-1]),
        "alpha_last": float(late.mean()) if len(late) else float("nan"),
    }
    return curves, summary


def _block_curves(times: np.ndarray, sums: np.ndarray, counts: np.ndarray) -> pd.DataFrame:
    """MSD (pooled over blocks), its local exponent and their jackknife errors.

    ``sums[b]`` and ``counts[b]`` are block ``b``'s summed squared displacements and
    sample counts at every lag; both estimators of a sweep task end here.
    """
    from rollers.analysis import local_exponent

    msd_mean = sums.sum(axis=0) / counts.sum(axis=0)
    alpha = np.asarray(local_exponent(times, msd_mean), dtype=float)
    msd_sem, alpha_sem = _jackknife(times, sums, counts, local_exponent)
    return pd.DataFrame(
        {
            "t": times,
            "msd": msd_mean,
            "msd_sem": msd_sem,
            "alpha": alpha,
            "alpha_sem": alpha_sem,
            "n": counts.sum(axis=0),
        }
    )


def _block_labels(table: pd.DataFrame, n_blocks: int) -> tuple[np.ndarray, str]:
    if "realization" in table and table["realization"].nunique() >= 2:
        return table["realization"].to_numpy(), "realizations"
    n_particles = table["particle"].nunique()
    n_groups = max(1, min(int(n_blocks), n_particles))
    codes = pd.factorize(table["particle"], sort=True)[0]
    return codes % n_groups, "particles"


def _jackknife(
    times: np.ndarray, sums: np.ndarray, counts: np.ndarray, local_exponent: Any
) -> tuple[np.ndarray, np.ndarray]:
    n_blocks = len(sums)
    if n_blocks < 2:
        nan = np.full(len(times), np.nan)
        return nan, nan.copy()
    total_sum, total_count = sums.sum(axis=0), counts.sum(axis=0)
    msd_loo = (total_sum - sums) / (total_count - counts)
    alpha_loo = np.array([local_exponent(times, m) for m in msd_loo], dtype=float)
    factor = (n_blocks - 1) / n_blocks
    msd_sem = np.sqrt(factor * ((msd_loo - msd_loo.mean(axis=0)) ** 2).sum(axis=0))
    alpha_sem = np.sqrt(factor * ((alpha_loo - alpha_loo.mean(axis=0)) ** 2).sum(axis=0))
    return msd_sem, alpha_sem


def _summary(table: pd.DataFrame, curves: pd.DataFrame, n_blocks: int, kind: str) -> dict:
    t = curves["t"].to_numpy()
    late_alpha = curves["alpha"].to_numpy()[t >= t[-1] / 10]
    late_alpha = late_alpha[np.isfinite(late_alpha)]
    n_real = int(table["realization"].nunique()) if "realization" in table else 1
    return {
        "n_particles": int(table["particle"].nunique()),
        "n_realizations": n_real,
        "n_blocks": int(n_blocks),
        "error_blocks": kind,
        "t_last": float(t[-1]),
        "msd_last": float(curves["msd"].iloc[-1]),
        "alpha_last": float(late_alpha.mean()) if len(late_alpha) else float("nan"),
    }
