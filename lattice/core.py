"""The obstacle set: post centres, their radii and the region they fill."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rollers.core import InputError, __version__, atomic_output, check_finite, check_positive
from rollers.core.jsonio import dumps_json
from rollers.core.parquet import read_parquet, write_parquet

_PARQUET_META_KEY = b"rollers_lattice"


@dataclass(frozen=True)
class Lattice:
    """A set of circular obstacles (posts) in a periodic box or an observation window.

    Parameters
    ----------
    centers : ndarray, shape (n, 2)
        Obstacle centres ``(x, y)`` in ``length_unit``. In a periodic box they lie in
        ``[0, Lx) x [0, Ly)``.
    l : float
        Interaction range: the repulsive torque acts within distance ``l`` of a centre
        (paper eq. 2, ``B(r) = B`` for ``r < l``).
    b : float or None
        Hard-core radius (the post radius); None for the pure finite-range model.
    box : (Lx, Ly) or None
        Periodic box size; None when the obstacles sit in an observation ``window``.
    window : (xmin, xmax, ymin, ymax) or None
        Observation region (e.g. the field of view of a post image).
    length_unit : {"um", "px", "l"}
        Unit of every length above.
    edge : ndarray of bool, shape (n,), optional
        True for posts cut by the image border (segmentation output).
    meta : dict
        Provenance: generation parameters, seed, segmentation settings.

    Notes
    -----
    The densities follow the paper: ``rho`` is the number of centres per unit area,
    ``rho_pi_b2 = rho pi b^2`` and ``rho_pi_l2 = rho pi l^2`` are the reduced densities
    (not area fractions; the covered fraction of Poisson discs is ``1 - exp(-rho pi r^2)``).
    """

    centers: np.ndarray
    l: float
    b: float | None = None
    box: tuple[float, float] | None = None
    window: tuple[float, float, float, float] | None = None
    length_unit: str = "l"
    edge: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        centers = np.asarray(self.centers, dtype=np.float64).reshape(-1, 2)
        check_finite("lattice centers", centers)
        object.__setattr__(self, "centers", centers)
        check_positive("interaction range l", self.l)
        if self.b is not None:
            check_positive("hard-core radius b", self.b)
        if self.box is None and self.window is None:
            raise InputError("a Lattice needs a periodic box or an observation window")
        if self.box is not None:
            box = (
                check_positive("box width", self.box[0]),
                check_positive("box height", self.box[1]),
            )
            object.__setattr__(self, "box", box)
        if self.window is not None:
            xmin, xmax, ymin, ymax = (float(v) for v in self.window)
            if not (xmax > xmin and ymax > ymin):
                raise InputError(
                    f"window must be (xmin, xmax, ymin, ymax) with max > min, got {self.window}"
                )
            object.__setattr__(self, "window", (xmin, xmax, ymin, ymax))
        if self.length_unit not in ("um", "px", "l"):
            raise InputError(
                f"unknown length_unit {self.length_unit!r}; expected 'um', 'px' or 'l'"
            )
        if self.edge is not None:
            edge = np.asarray(self.edge, dtype=bool).reshape(-1)
            if edge.shape[0] != centers.shape[0]:
                raise InputError(f"edge flags: {edge.shape[0]} for {centers.shape[0]} centres")
            object.__setattr__(self, "edge", edge)

    @property
    def n(self) -> int:
        """Number of obstacles."""
        return int(self.centers.shape[0])

    @property
    def area(self) -> float:
        """Area of the box (periodic) or of the window."""
        if self.box is not None:
            return self.box[0] * self.box[1]
        xmin, xmax, ymin, ymax = self.window  # type: ignore[misc]
        return (xmax - xmin) * (ymax - ymin)

    @property
    def rho(self) -> float:
        """Number density of obstacle centres, per unit area."""
        return self.n / self.area

    @property
    def rho_pi_l2(self) -> float:
        """Reduced density ``rho pi l^2`` (paper Figs. 3-4)."""
        return self.rho * math.pi * self.l**2

    @property
    def rho_pi_b2(self) -> float:
        """Reduced density ``rho pi b^2`` (paper Figs. 1-2, 5); NaN without a hard core."""
        return math.nan if self.b is None else self.rho * math.pi * self.b**2

    def covered_fraction(self, radius: float | None = None) -> float:
        """Expected area fraction covered by discs of ``radius`` (default ``b``, else ``l``).

        For Poisson centres it is ``1 - exp(-rho pi r^2)``.
        """
        r = radius if radius is not None else (self.b if self.b is not None else self.l)
        return 1.0 - math.exp(-self.rho * math.pi * r**2)

    def to_frame(self) -> pd.DataFrame:
        """The centres as a DataFrame with columns ``x``, ``y`` (and ``edge``)."""
        frame = pd.DataFrame({"x": self.centers[:, 0], "y": self.centers[:, 1]})
        if self.edge is not None:
            frame["edge"] = self.edge
        return frame

    def scaled(self, factor: float, length_unit: str) -> Lattice:
        """Return the same lattice with every length multiplied by ``factor``."""
        check_positive("scale factor", factor)
        return Lattice(
            centers=self.centers * factor,
            l=self.l * factor,
            b=None if self.b is None else self.b * factor,
            box=None if self.box is None else (self.box[0] * factor, self.box[1] * factor),
            window=None if self.window is None else tuple(v * factor for v in self.window),
            length_unit=length_unit,
            edge=self.edge,
            meta={**self.meta, "scaled_by": factor},
        )

    def describe(self) -> dict[str, Any]:
        """Summary numbers: count, densities and covered fractions."""
        return {
            "n": self.n,
            "length_unit": self.length_unit,
            "l": self.l,
            "b": self.b,
            "area": self.area,
            "rho": self.rho,
            "rho_pi_l2": self.rho_pi_l2,
            "rho_pi_b2": None if self.b is None else self.rho_pi_b2,
            "covered_fraction": self.covered_fraction(),
        }

    def _meta_json(self) -> dict[str, Any]:
        return {
            "l": self.l,
            "b": self.b,
            "box": None if self.box is None else list(self.box),
            "window": None if self.window is None else list(self.window),
            "length_unit": self.length_unit,
            "meta": self.meta,
            "version": __version__,
        }


def save_lattice(lattice: Lattice, path: str | os.PathLike[str]) -> None:
    """Write ``lattice`` to ``.parquet`` (centres as rows) or ``.json``; atomic."""
    suffix = os.fspath(path).rsplit(".", 1)[-1].lower()
    meta = lattice._meta_json()
    if suffix == "json":
        payload = {**meta, "centers": lattice.centers.tolist()}
        if lattice.edge is not None:
            payload["edge"] = lattice.edge.tolist()
        with atomic_output(path) as tmp:
            tmp.write_text(dumps_json(payload))
        return
    if suffix != "parquet":
        raise InputError(f"{os.fspath(path)}: lattice files must end in .parquet or .json")
    write_parquet(lattice.to_frame(), path, _PARQUET_META_KEY, meta)


def load_lattice(path: str | os.PathLike[str]) -> Lattice:
    """Read a lattice written by :func:`save_lattice`."""
    name = os.fspath(path)
    if not os.path.exists(name):
        raise InputError(f"{name}: no such file")
    if name.lower().endswith(".json"):
        try:
            payload = json.loads(Path(name).read_text())
        except json.JSONDecodeError as error:
            raise InputError(f"{name}: not valid JSON ({error})") from None
        centers = np.asarray(payload.pop("centers"), dtype=np.float64).reshape(-1, 2)
        edge = payload.pop("edge", None)
    else:
        frame, payload = read_parquet(name, _PARQUET_META_KEY, "lattice")
        centers = frame[["x", "y"]].to_numpy(dtype=np.float64)
        edge = frame["edge"].to_numpy() if "edge" in frame else None
    payload.pop("version", None)
    return Lattice(
        centers=centers,
        l=payload["l"],
        b=payload["b"],
        box=None if payload["box"] is None else tuple(payload["box"]),
        window=None if payload["window"] is None else tuple(payload["window"]),
        length_unit=payload["length_unit"],
        edge=edge,
        meta=payload.get("meta", {}),
    )
