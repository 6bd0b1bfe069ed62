"""The model matched to an experiment (paper section "Origin of the localization transition").

For the measured ``v0``, obstacle density ``rho pi b^2``, post radius ``b`` and interaction
range ``l`` (the radial-density plateau, paper Fig. 1a), the matching model is ``B l/v0 =
5`` finite-range repulsion plus a hard core of radius ``b`` with ``B_hc l/v0 = 100`` (paper
Fig. 5), at the reduced density ``rho pi l^2`` and hard core ``b / l``
(:func:`match_model`). Its curves come from the bundled reference curves
(:func:`reference_model_curves`: study ``hardcore``, MSD and alpha(t) rescaled to the
experiment's ``l`` and ``v0``) or from a simulation run on the spot
(:func:`simulated_model_curves`: MSD, alpha(t), VACF and speed PDF through the same
:mod:`rollers.analysis` functions as the experiment), in the experiment's units (um, s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from rollers.core import InputError, check_positive
from rollers.core.jsonio import to_jsonable

#: The paper's model of the experiment (Fig. 5): B l/v0 = 5 plus a hard core.
B_EXPERIMENT = 5.0
B_HARD_CORE = 100.0
#: Bundled studies of that model, best first: ``hardcore`` (b = l/2, the experiment's
#: l = 2 b, over rho pi b^2 = 0.05-1.4), then paper Fig. 5 (b varied at rho pi l^2 = 2.05).
REFERENCE_STUDIES = ("hardcore", "fig5", "fig5_reduced")
#: Relative mismatch of the hard-core density beyond which the match is flagged.
REFERENCE_TOLERANCE = 0.2


class ReferenceUnavailable(InputError):
    """The bundled reference curves cannot serve this comparison (missing files)."""


@dataclass(frozen=True)
class ModelMatch:
    """The model parameters matching a measured experiment, in both unit systems.

    Attributes
    ----------
    v0 : float
        Typical speed, um/s.
    l : float
        Interaction range, um (radial-density plateau, else 2 b).
    b : float
        Post radius (hard core), um.
    rho_pi_b2 : float
        Measured reduced density rho pi b^2.
    rho_pi_l2 : float
        The model's reduced density rho pi l^2.
    b_over_l : float
        The model's hard-core radius in units of l.
    B, B_hc : float
        Torque strengths B l/v0 and B_hc l/v0.
    D : float
        The measured angular diffusivity, 1/s (reported; the paper's model has no noise).
    l_source : str
        "radial density" or "2 b (radial-density plateau not measured)".
    """

    v0: float
    l: float
    b: float
    rho_pi_b2: float
    rho_pi_l2: float
    b_over_l: float
    B: float = B_EXPERIMENT
    B_hc: float = B_HARD_CORE
    D: float = math.nan
    l_source: str = "radial density"

    @property
    def time_unit_s(self) -> float:
        """The model's time unit l/v0 in seconds."""
        return self.l / self.v0


def match_model(
    *,
    v0_um_s: float,
    rho_pi_b2: float,
    b_um: float,
    l_um: float | None = None,
    D: float = math.nan,
) -> ModelMatch:
    """The paper's model of the experiment at the measured parameters (paper Fig. 5).

    Parameters
    ----------
    v0_um_s : float
        Typical speed v0 (peak of the speed PDF), um/s.
    rho_pi_b2 : float
        Obstacle density rho pi b^2 (>= 0).
    b_um : float
        Post radius b, um: the hard core of the model.
    l_um : float, optional
        Interaction range l from the radial-density plateau (Fig. 1a), um. Used when
        given and larger than ``b`` (the hard core sits inside the interaction disc);
        otherwise ``l = 2 b``, the reference experiment's ratio.
    D : float
        Measured angular diffusivity, 1/s, carried along for the report.

    Returns
    -------
    ModelMatch
        ``B l/v0 = 5``, ``B_hc l/v0 = 100``, ``rho pi l^2 = rho pi b^2 (l/b)^2``, ``b/l``.
    """
    if not (v0_um_s is not None and v0_um_s > 0):
        raise InputError("cannot match the model: the typical speed v0 was not measured")
    if not (rho_pi_b2 is not None and rho_pi_b2 >= 0):
        raise InputError("cannot match the model: the obstacle density was not measured")
    b = check_positive("post radius b", b_um)
    if l_um is not None and math.isfinite(l_um) and l_um > b:
        l, source = float(l_um), "radial density"
    else:
        l, source = 2.0 * b, "2 b (radial-density plateau not measured)"
    return ModelMatch(
        v0=float(v0_um_s),
        l=l,
        b=b,
        rho_pi_b2=float(rho_pi_b2),
        rho_pi_l2=float(rho_pi_b2) * (l / b) ** 2,
        b_over_l=b / l,
        D=float(D),
        l_source=source,
    )


def reference_model_curves(
    match: ModelMatch, folder: str | None = None
) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """MSD and alpha(t) of the bundled study point nearest to ``match``, in um and s.

    Parameters
    ----------
    match : ModelMatch
    folder : path-like, optional
        Folder of the reference curves (default: the bundled ``rollers.data/reference``).

    Returns
    -------
    curves : dict
        ``msd`` (t, msd, msd_sem) and ``alpha_t`` (t, alpha, alpha_sem).
    info : dict
        The study and the bundled point used (its hard-core density, rho pi l^2, b/l) and
        ``warnings`` (the nearest point's hard-core density is off by more than
        :data:`REFERENCE_TOLERANCE`).

    Raises
    ------
    ReferenceUnavailable
        When none of :data:`REFERENCE_STUDIES` is bundled.
    """
    from rollers.simulate.reference_curves import (
        REFERENCE_DIR,
        list_references,
        load_reference,
    )

    available = [study for study in REFERENCE_STUDIES if study in list_references(folder)]
    if not available:
        where = folder if folder is not None else REFERENCE_DIR
        raise ReferenceUnavailable(
            f"no bundled reference curves {list(REFERENCE_STUDIES)} in {where}"
        )
    study = available[0]
    curves = load_reference(study, l=match.l, v0=match.v0, b=match.b, folder=folder)
    point = _nearest_hard_core_point(curves, match)
    by = curves.attrs.get("point_columns", [])
    used = float(point["phi_hard_core"].iloc[0])
    info = {
        "source": "reference",
        "study": study,
        "point": {c: to_jsonable(point[c].iloc[0]) for c in by if c in point},
        "hard_core_rho_pi_b2_used": used,
        "warnings": [],
    }
    if abs(used - match.rho_pi_b2) > REFERENCE_TOLERANCE * max(match.rho_pi_b2, 1e-9):
        info["warnings"].append(
            f"the nearest bundled curve ({study}) has hard-core density rho pi b^2 = "
            f"{used:.3g}, the movie {match.rho_pi_b2:.3g}: the model simulated at the "
            "movie's own density (source 'simulate') is the closer comparison"
        )
    msd = point[["t", "msd"] + (["msd_sem"] if "msd_sem" in point else [])]
    alpha = point[["t", "alpha"] + (["alpha_sem"] if "alpha_sem" in point else [])]
    return {"msd": msd.reset_index(drop=True), "alpha_t": alpha.reset_index(drop=True)}, info


def _nearest_hard_core_point(curves: pd.DataFrame, match: ModelMatch) -> pd.DataFrame:
    """The bundled curve whose hard-core density rho pi b^2 (b the model's own hard core)
    is nearest the experiment's; ties broken by rho pi l^2.

    Localisation is set by the hard cores alone (paper, last section), so the model's
    ``rho_pi_l2 * b**2`` (b in l) is matched to the measured rho pi b^2 first.
    """
    by = curves.attrs.get("point_columns", [])
    if "b" not in curves or "rho_pi_l2" not in curves:
        raise InputError("reference curves: need 'b' and 'rho_pi_l2' columns")
    curves = curves.assign(phi_hard_core=curves["rho_pi_l2"] * curves["b"] ** 2)
    points = curves.drop_duplicates(by)
    target = max(match.rho_pi_b2, 1e-9)
    distance = (points["phi_hard_core"] - target).abs() / target + 0.1 * (
        points["rho_pi_l2"] - match.rho_pi_l2
    ).abs() / max(match.rho_pi_l2, 1e-9)
    best = points.loc[distance.idxmin(), by]
    return curves[(curves[by] == best).all(axis=1)].reset_index(drop=True)


def simulated_model_curves(
    match: ModelMatch,
    duration_s: float,
    dt_s: float,
    *,
    n_particles: int = 200,
    n_realizations: int = 2,
    box_l: float = 40.0,
    seed: int = 0,
    progress: bool = False,
) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """Simulate the matching model for the movie's duration; its curves in um and s.

    The simulated table goes through the same :mod:`rollers.analysis` functions as the
    experiment (speed PDF, MSD, VACF, local exponent) at the movie's frame interval.
    """
    from rollers.analysis import local_exponent, make_table, msd_vacf, speed_pdf, typical_speed
    from rollers.simulate import SimParams, simulate

    tau = match.time_unit_s
    n_out = max(2, round(duration_s / dt_s))
    stride = max(1, n_out // 3000)  # cap the output size; keep the movie's sampling if small
    params = SimParams(
        B=match.B,
        rho_pi_l2=match.rho_pi_l2,
        b=min(1.0, match.b_over_l),
        B_hc=match.B_hc,
        D=0.0,
        box=box_l,
        n_particles=int(n_particles),
        n_realizations=int(n_realizations),
        t_max=duration_s / tau,
        dt_out=dt_s * stride / tau,
        seed=int(seed),
    )
    table = simulate(params, progress=progress)
    physical = table[["particle", "frame", "x", "y"]].copy()
    physical[["x", "y"]] *= match.l
    physical = make_table(
        physical,
        length_unit="um",
        time_unit="s",
        dt=params.dt_out * tau,
        source="simulate",
        params=params.to_dict(),
    )
    centers, density = speed_pdf(physical)
    msd, vacf = msd_vacf(physical)
    t = msd["t"].to_numpy()
    curves = {
        "speed_pdf": pd.DataFrame({"v": centers, "pdf": density}),
        "msd": msd,
        "vacf": vacf,
        "alpha_t": pd.DataFrame({"t": t, "alpha": local_exponent(t, msd["msd"].to_numpy())}),
    }
    info = {
        "source": "simulate",
        "params": params.to_dict(),
        "v0_model": typical_speed((centers, density)),
    }
    return curves, info


def model_alpha(
    msd: pd.DataFrame, match: ModelMatch, *, start: float, width: float
) -> dict[str, float | None]:
    """alpha of the model's MSD in the experiment's windows of ``v0 t / (2b)`` (Fig. 2d)."""
    from rollers.analysis import windowed_exponent

    fit = windowed_exponent(
        np.asarray(msd["t"]), np.asarray(msd["msd"]), match.v0, match.b, width=width, start=start
    )
    return {"alpha": to_jsonable(fit.alpha), "alpha_sd": to_jsonable(fit.alpha_sd)}
