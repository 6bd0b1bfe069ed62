"""Parameters of a simulation of the roller model (paper eqs. 1-2), in reduced units.

Lengths are in units of the interaction range ``l`` and times in ``l / v0``, so the roller
speed is 1, the torque strengths ``B`` and ``B_hc`` are ``B l / v0`` and ``B_hc l / v0``,
and the rotational diffusivity ``D`` is ``D l / v0``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rollers.core import InputError, check_positive
from rollers.core.jsonio import to_jsonable

if TYPE_CHECKING:
    import numpy as np

PLACEMENTS = ("outside", "anywhere")
#: Integrators of :func:`rollers.simulate.simulate`: exact free flight with adaptive
#: Dormand-Prince steps, or the paper's forward Euler.
ENGINES = ("fast", "reference")
#: Loosest step tolerance of the fast engine (see ``SimParams.tol``).
MAX_TOL = 1e-3


@dataclass(frozen=True)
class SimParams:
    """Everything that defines a simulated ensemble (paper section "Numerical simulations").

    Parameters
    ----------
    B : float
        Finite-range repulsion strength ``B l / v0`` (paper eq. 2); 5 mimics the
        experiment, 100 the strong limit. > 0.
    rho_pi_l2 : float
        Obstacle density ``rho pi l^2`` (Poisson centres, overlapping), >= 0.
    b : float or None
        Hard-core radius in units of ``l``, ``0 < b <= 1``; None for no hard core
        (paper Figs. 3-4). The hard core adds a torque of strength ``B_hc`` within ``b``
        (paper Fig. 5).
    B_hc : float
        Hard-core torque strength, units ``v0 / l``; default 100 as in the paper.
    D : float
        Rotational diffusivity, units ``v0 / l`` (0 in the paper's simulations).
    box : float
        Side of the periodic square box, in ``l`` (paper: 200 or 1000). >= 4.
    n_particles : int
        Rollers per disorder realisation (non-interacting).
    n_realizations : int
        Independent obstacle draws; each gets ``n_particles`` rollers.
    t_max : float
        Duration, in ``l / v0``.
    dt_out : float or None
        Uniform output step, in ``l / v0``; None when ``points_per_decade`` is set.
    points_per_decade : int or None
        Log-spaced output: ``t = 0`` then this many times per decade from ``log_t_min``
        to ``t_max`` (for long runs; the table then has ``uniform=False`` and a ``t``).
    log_t_min : float
        First positive output time of log sampling, in ``l / v0``.
    placement : {"outside", "anywhere"}
        Initial positions: uniform outside every hard core (or outside every interaction
        disc when there is no hard core), or uniform anywhere. Headings are uniform.
    seed : int
        Seed of everything random (obstacles, starts, noise).
    tol : float
        Absolute error tolerance per step of the fast engine's adaptive integrator
        (positions in ``l``, heading in rad), at most ``MAX_TOL`` = 1e-3: looser steps let a
        roller pushed against one boundary by two overlapping discs cross it at every step
        (measured at rho pi l^2 = 7.8: 18 us per roller per l/v0 at 1e-3, 2000 at 1e-2).
    noise_dt : float
        Grid step of the fast engine's Gaussian heading increments when ``D > 0``, in
        ``l / v0``; the output times are on this grid's refinement (see Notes).
    dt_scale : float
        Multiplier of the reference engine's step ``1e-3 / B min[1, 1/|sum_j u_j.v|]``
        (1 = the paper's scheme; smaller values for dt -> 0 extrapolation).
    msd_dt : float or None
        Sampling step (``l / v0``) of the time-origin-averaged MSD accumulated inside the
        engine (:mod:`simulate.multitau`, returned by :func:`simulate.simulate_ensemble`);
        None: not accumulated. Its lags start at ``msd_dt``.
    msd_points : int
        Positions kept per level of that multiple-tau correlator (even, >= 4).

    Notes
    -----
    With noise, the fast engine kicks the heading at multiples of ``noise_dt`` by exact
    Gaussian increments of variance ``2 D noise_dt`` and integrates the deterministic
    dynamics exactly (free flight) or adaptively (inside discs) in between.
    """

    B: float = 5.0
    rho_pi_l2: float = 1.0
    b: float | None = None
    B_hc: float = 100.0
    D: float = 0.0
    box: float = 200.0
    n_particles: int = 100
    n_realizations: int = 1
    t_max: float = 100.0
    dt_out: float | None = 0.1
    points_per_decade: int | None = None
    log_t_min: float = 0.01
    placement: str = "outside"
    seed: int = 0
    tol: float = 1e-9
    noise_dt: float = 0.01
    dt_scale: float = 1.0
    msd_dt: float | None = None
    msd_points: int = 16

    def __post_init__(self) -> None:
        self._check_types()
        check_positive("B (B l/v0)", self.B)
        check_positive("obstacle density rho_pi_l2", self.rho_pi_l2, allow_zero=True)
        if self.b is not None:
            check_positive("hard-core radius b", self.b)
            if self.b > 1.0:
                raise InputError(
                    f"hard-core radius b = {self.b:g} l exceeds the interaction range l; "
                    "the hard core must sit inside the interaction disc (b <= 1)"
                )
        check_positive("hard-core strength B_hc", self.B_hc)
        check_positive("rotational diffusivity D", self.D, allow_zero=True)
        box = check_positive("box side", self.box)
        if box < 4.0:
            raise InputError(
                f"box side {box:g} l is too small: the neighbour search needs at least 4 l"
            )
        _check_count("n_particles", self.n_particles)
        _check_count("n_realizations", self.n_realizations)
        check_positive("t_max", self.t_max)
        self._check_sampling()
        if self.placement not in PLACEMENTS:
            raise InputError(f"placement must be one of {list(PLACEMENTS)}, got {self.placement!r}")
        if not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise InputError(f"seed must be a non-negative integer, got {self.seed!r}")
        check_positive("tol", self.tol)
        if self.tol > MAX_TOL:
            raise InputError(
                f"tol = {self.tol:g} is looser than {MAX_TOL:g}: in overlapping discs the fast "
                "engine then chatters along a disc boundary (every step a crossing, ~100x "
                f"slower); use tol <= {MAX_TOL:g}"
            )
        check_positive("noise_dt", self.noise_dt)
        check_positive("dt_scale", self.dt_scale)
        if self.msd_dt is not None:
            check_positive("msd_dt", self.msd_dt)
            if self.msd_dt > self.t_max:
                raise InputError(f"msd_dt = {self.msd_dt:g} exceeds t_max = {self.t_max:g}")
        points = _check_count("msd_points", self.msd_points)
        if points < 4 or points % 2:
            raise InputError(f"msd_points must be an even integer >= 4, got {points}")
        if self.placement == "outside" and self._free_fraction() < 1e-6:
            raise InputError(
                f"placement 'outside': the free area fraction {self._free_fraction():.2g} "
                "is too small to place rollers; use placement='anywhere'"
            )

    def _check_types(self) -> None:
        # check_positive would read "10" as 10 and keep the string: refuse it here.
        optional = ("b", "dt_out", "points_per_decade", "msd_dt")
        for item in dataclasses.fields(self):
            value = getattr(self, item.name)
            if value is None and item.name in optional:
                continue
            if item.name == "placement":
                expected, ok = "a string", isinstance(value, str)
            elif item.name in (
                "n_particles",
                "n_realizations",
                "points_per_decade",
                "seed",
                "msd_points",
            ):
                expected = "an integer"
                ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
            else:
                expected = "a number"
                ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if not ok:
                raise InputError(
                    f"SimParams.{item.name} must be {'None or ' if item.name in optional else ''}"
                    f"{expected}, got {type(value).__name__} {value!r}"
                )

    def n_output_times(self) -> int:
        """Number of output times (without building them: a typo must not allocate 8 TB)."""
        if self.dt_out is not None:
            return math.floor(self.t_max / self.dt_out * (1 + 1e-12)) + 1
        decades = math.log10(self.t_max / self.log_t_min)
        return math.floor(decades * int(self.points_per_decade) * (1 + 1e-12)) + 3

    def n_obstacles(self) -> float:
        """Expected number of obstacles of one realisation, ``rho box^2``."""
        return self.rho_pi_l2 / math.pi * self.box**2

    def _check_sampling(self) -> None:
        if (self.dt_out is None) == (self.points_per_decade is None):
            raise InputError("give exactly one of dt_out (uniform) or points_per_decade (log)")
        if self.dt_out is not None:
            check_positive("dt_out", self.dt_out)
            if self.dt_out > self.t_max:
                raise InputError(
                    f"dt_out = {self.dt_out:g} exceeds t_max = {self.t_max:g}: "
                    "there would be no output after t = 0"
                )
        else:
            _check_count("points_per_decade", self.points_per_decade)
            check_positive("log_t_min", self.log_t_min)
            if self.log_t_min >= self.t_max:
                raise InputError(
                    f"log_t_min = {self.log_t_min:g} must be below t_max = {self.t_max:g}"
                )

    def _free_fraction(self) -> float:
        radius = 1.0 if self.b is None else self.b
        return math.exp(-self.rho_pi_l2 * radius**2)

    @property
    def uniform(self) -> bool:
        """Whether the output is uniform in time."""
        return self.dt_out is not None

    def output_times(self) -> np.ndarray:
        """Output times, starting at 0, in ``l / v0``.

        Uniform: ``k dt_out`` up to ``t_max``. Log: 0 then
        ``log_t_min * 10**(k / points_per_decade)`` up to ``t_max`` (``t_max`` included).
        """
        import numpy as np  # here, so that the command line's defaults do not load numpy

        if self.dt_out is not None:
            n = math.floor(self.t_max / self.dt_out * (1 + 1e-12))
            return np.arange(n + 1) * self.dt_out
        ppd = int(self.points_per_decade)  # type: ignore[arg-type]
        decades = math.log10(self.t_max / self.log_t_min)
        k = np.arange(math.floor(decades * ppd * (1 + 1e-12)) + 1)
        times = self.log_t_min * 10.0 ** (k / ppd)
        if times[-1] < self.t_max * (1 - 1e-12):
            times = np.append(times, self.t_max)
        return np.concatenate([[0.0], times])

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict of every field (the table's ``attrs["params"]``)."""
        return {f.name: to_jsonable(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SimParams:
        """Rebuild from :meth:`to_dict` output; keys that are not fields (``engine``...) are
        ignored, so ``SimParams.from_dict(table.attrs["params"])`` works."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in names})


def _check_count(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise InputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)
