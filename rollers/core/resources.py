"""Where the bundled data lives, in a checkout and in an installed wheel alike."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def data_path(*parts: str) -> Path:
    """Path of a bundled file or folder under :mod:`rollers.data`.

    Found with :mod:`importlib.resources`, so it points into the repository's ``data/``
    folder in an editable install and into ``site-packages/rollers/data`` in a wheel.

    Parameters
    ----------
    *parts : str
        Path components below the data package, e.g. ``("reference", "fig4.parquet")``.

    Returns
    -------
    pathlib.Path
        The location; it may not exist (callers say what is missing).
    """
    return Path(str(files("rollers.data").joinpath(*parts)))
