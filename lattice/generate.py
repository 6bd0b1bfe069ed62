"""Random obstacle sets: Poisson points in a periodic box (the paper's model lattices).

The paper (section "Numerical simulations") places the post centres uniformly at random
in a periodic square box; posts overlap freely. The number of centres is itself Poisson
distributed with mean ``rho * Lx * Ly``, so that the centres form a homogeneous Poisson
point process of intensity ``rho`` (independent counts in disjoint regions).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from rollers.lattice.core import Lattice

from rollers.core import InputError, check_positive

SeedLike = int | np.random.Generator | np.random.SeedSequence | None


def poisson_lattice(
    rho: float | None = None,
    box: float | Sequence[float] = 200.0,
    l: float = 1.0,
    b: float | None = None,
    seed: SeedLike = None,
    length_unit: str = "l",
    *,
    rho_pi_l2: float | None = None,
    rho_pi_b2: float | None = None,
) -> Lattice:
    """Draw a Poisson lattice of overlapping posts in a periodic box.

    Give the density in exactly one of three ways: ``rho`` (centres per unit area),
    ``rho_pi_l2 = rho pi l^2`` (paper Figs. 3-4, the finite-range model) or
    ``rho_pi_b2 = rho pi b^2`` (paper Figs. 1-2 and 5, needs ``b``).

    Parameters
    ----------
    rho : float, optional
        Number density of centres, per ``length_unit``^2, >= 0.
    box : float or (Lx, Ly)
        Periodic box size in ``length_unit``; a single number is a square of that side.
        Default 200 (the paper's 200 l box).
    l : float
        Interaction range (paper eq. 2), > 0. Default 1 (reduced units).
    b : float, optional
        Hard-core radius, 0 < b <= l; None for the pure finite-range model.
    seed : int, Generator or SeedSequence, optional
        Source of randomness; the same seed gives the same lattice.
    length_unit : {"l", "um", "px"}
        Unit of every length.
    rho_pi_l2, rho_pi_b2 : float, optional, keyword only
        The density in reduced form instead of ``rho``.

    Returns
    -------
    Lattice
        Centres in ``[0, Lx) x [0, Ly)``, with ``box`` set and the generation parameters
        (``rho``, ``seed`` when it is an int, ``generator="poisson"``) in ``meta``.

    Raises
    ------
    InputError
        No density or more than one, a negative density, ``rho_pi_b2`` without ``b``,
        ``b > l``, or a non-positive box side or range.

    Examples
    --------
    >>> lat = poisson_lattice(rho_pi_l2=1.17, box=50.0, seed=1)
    >>> round(lat.rho_pi_l2, 1)  # close to 1.17, Poisson fluctuations of the count
    1.2
    """
    check_positive("interaction range l", l)
    if b is not None:
        check_positive("hard-core radius b", b)
        if b > l:
            raise InputError(
                f"hard-core radius b = {b:g} exceeds the interaction range l = {l:g}; "
                "the hard core sits inside the interaction disc (b <= l)"
            )
    rho = _density_from_arguments(rho, l, b, rho_pi_l2, rho_pi_b2)
    box_xy = _box_pair(box)
    rng = np.random.default_rng(seed)
    n_centres = int(rng.poisson(rho * box_xy[0] * box_xy[1]))
    centres = rng.random((n_centres, 2)) * np.asarray(box_xy)
    meta = {
        "generator": "poisson",
        "rho": rho,
        "rho_pi_l2": rho * math.pi * l**2,
        "seed": seed if isinstance(seed, int | None) else repr(seed),
    }
    return Lattice(centers=centres, l=l, b=b, box=box_xy, length_unit=length_unit, meta=meta)


def poisson_lattice_reduced(
    *,
    rho_pi_l2: float | None = None,
    rho_pi_b2: float | None = None,
    box: float | Sequence[float] = 200.0,
    b: float | None = None,
    seed: SeedLike = None,
) -> Lattice:
    """Poisson lattice in reduced units (length ``l = 1``), density given as rho pi l^2 or b^2.

    Shorthand for ``poisson_lattice(rho_pi_l2=..., box=box, l=1.0, b=b, seed=seed)``;
    see :func:`poisson_lattice`.
    """
    return poisson_lattice(box=box, l=1.0, b=b, seed=seed, rho_pi_l2=rho_pi_l2, rho_pi_b2=rho_pi_b2)


def _density_from_arguments(
    rho: float | None,
    l: float,
    b: float | None,
    rho_pi_l2: float | None,
    rho_pi_b2: float | None,
) -> float:
    """Return rho from whichever one of the three density arguments was given."""
    given = {
        name: value
        for name, value in (("rho", rho), ("rho_pi_l2", rho_pi_l2), ("rho_pi_b2", rho_pi_b2))
        if value is not None
    }
    if len(given) != 1:
        raise InputError(
            "give the obstacle density once, as rho, rho_pi_l2 or rho_pi_b2; got "
            + (", ".join(given) if given else "none")
        )
    name, value = next(iter(given.items()))
    value = check_positive(f"obstacle density {name}", value, allow_zero=True)
    if name == "rho":
        return value
    if name == "rho_pi_l2":
        return value / (math.pi * l**2)
    if b is None:
        raise InputError("rho_pi_b2 needs a hard-core radius b")
    return value / (math.pi * b**2)


def _box_pair(box: float | Sequence[float]) -> tuple[float, float]:
    """Return the periodic box as ``(Lx, Ly)``; a number means a square."""
    if np.ndim(box) == 0:
        side = check_positive("box side", box)  # type: ignore[arg-type]
        return (side, side)
    sides = list(box)  # type: ignore[arg-type]
    if len(sides) != 2:
        raise InputError(f"box must be a side or (Lx, Ly), got {box!r}")
    return (check_positive("box width Lx", sides[0]), check_positive("box height Ly", sides[1]))
