"""Statistics of roller trajectories (Morin et al., Figs. 1-3) on the trajectory table.

This package owns the trajectory table (:mod:`analysis.table`); tracking and simulate
produce it, nothing here imports them.

========================================  =================================================
function                                  figure of the paper
========================================  =================================================
:func:`velocities`, :func:`speed_pdf`,    2a: speed PDF and typical speed v0
:func:`typical_speed`
:func:`vacf`, :func:`angular_diffusivity` 2b: heading autocorrelation, D = 1 / t_half
:func:`diffusivity_vs_density`            2b: D versus rho pi b^2, linear fit
:func:`msd`, :func:`msd_from_origin`      2c, 3a: mean squared displacement
:func:`localization_error`                static tracking error, subtracted from the MSD
:func:`compute_drift`, :func:`drift_summary`, ensemble drift (trackpy's), reported; removed
:func:`subtract_drift`                    only on request
:func:`local_exponent`                    3b: alpha(t) = dlog MSD / dlog t
:func:`windowed_exponent`                 2d: alpha from 7 windowed power-law fits
:func:`cluster_extent`                    1b-e: explored clusters, l_c / L
:func:`exit_times`, :func:`tail_exponent`  4b: residences in cages, whether alpha -> 1
:func:`radial_density`,                   1a: density around isolated posts, range l
:func:`plateau_range`
:func:`summarize`                         the numbers of ``rollers analyze``
:mod:`analysis.plots`                     the figures (matplotlib Figures)
========================================  =================================================
"""

from rollers.analysis.clusters import ClusterExtent, cluster_extent
from rollers.analysis.correlations import (
    AngularDiffusivity,
    PerParticle,
    angular_diffusivity,
    emsd,
    half_time,
    msd,
    msd_from_origin,
    msd_per_particle,
    msd_vacf,
    vacf,
    vacf_per_particle,
)
from rollers.analysis.density import (
    disc_rectangle_area,
    isolated_obstacles,
    plateau_range,
    radial_density,
)
from rollers.analysis.drift import DriftReport, compute_drift, drift_summary, subtract_drift
from rollers.analysis.escape import TailExponent, exit_times, tail_exponent
from rollers.analysis.exponent import WindowedExponent, local_exponent, windowed_exponent
from rollers.analysis.formats import read_table
from rollers.analysis.kinematics import speed_pdf, typical_speed, velocities
from rollers.analysis.noise import localization_error
from rollers.analysis.summary import Analysis, analyze_table, summarize
from rollers.analysis.table import (
    LENGTH_UNITS,
    META_KEYS,
    REQUIRED_COLUMNS,
    TIME_UNITS,
    concat_tables,
    cut_window,
    frame_times,
    from_trackpy,
    make_table,
    physical_units,
    table_meta,
    validate_table,
    write_table,
)
from rollers.analysis.trends import LinearFit, diffusivity_vs_density, linear_fit

__all__ = [
    "LENGTH_UNITS",
    "META_KEYS",
    "REQUIRED_COLUMNS",
    "TIME_UNITS",
    "Analysis",
    "AngularDiffusivity",
    "ClusterExtent",
    "DriftReport",
    "LinearFit",
    "PerParticle",
    "TailExponent",
    "WindowedExponent",
    "analyze_table",
    "angular_diffusivity",
    "cluster_extent",
    "compute_drift",
    "concat_tables",
    "cut_window",
    "diffusivity_vs_density",
    "disc_rectangle_area",
    "drift_summary",
    "emsd",
    "exit_times",
    "frame_times",
    "from_trackpy",
    "half_time",
    "isolated_obstacles",
    "linear_fit",
    "local_exponent",
    "localization_error",
    "make_table",
    "msd",
    "msd_from_origin",
    "msd_per_particle",
    "msd_vacf",
    "physical_units",
    "plateau_range",
    "radial_density",
    "read_table",
    "speed_pdf",
    "subtract_drift",
    "summarize",
    "table_meta",
    "tail_exponent",
    "typical_speed",
    "vacf",
    "vacf_per_particle",
    "validate_table",
    "velocities",
    "windowed_exponent",
    "write_table",
]


def __getattr__(name: str):
    # analysis.plots (matplotlib) and analysis.theory load on first use.
    if name in ("plots", "theory"):
        import importlib

        return importlib.import_module(f"rollers.analysis.{name}")
    raise AttributeError(f"module 'rollers.analysis' has no attribute {name!r}")
