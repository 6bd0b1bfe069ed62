"""Statistics of roller trajectories (Morin et al., Figs. 1-3) on the trajectory table.

This package owns the trajectory table (:mod:`analysis.table`); tracking and simulate
produce it, nothing here imports them.
"""

from analysis.table import (
    LENGTH_UNITS,
    META_KEYS,
    REQUIRED_COLUMNS,
    TIME_UNITS,
    concat_tables,
    cut_window,
    frame_times,
    make_table,
    read_table,
    table_meta,
    validate_table,
    write_table,
)

__all__ = [
    "LENGTH_UNITS",
    "META_KEYS",
    "REQUIRED_COLUMNS",
    "TIME_UNITS",
    "concat_tables",
    "cut_window",
    "frame_times",
    "make_table",
    "read_table",
    "table_meta",
    "validate_table",
    "write_table",
]
