"""``rollers simulate -o OUT.parquet [model options]``: simulate rollers among random posts."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from rollers.commands._options import add_quiet_flag
from rollers.core import InputError, check_output_path, check_positive
from rollers.simulate.params import ENGINES, SimParams

_DEFAULTS = SimParams()

DESCRIPTION = f"""\
Simulate Quincke rollers among Poisson posts (Morin et al. eqs. 1-2): constant speed v0,
heading turned away from every post within the interaction range l at rate B, plus an
optional hard core (radius b, strength B_hc) and rotational noise D. Writes a trajectory
table (Parquet, written atomically) with every parameter in its metadata.

Units. Every model option is in reduced units: lengths in l, times in l/v0, so B, B_hc and
D are B l/v0, B_hc l/v0 and D l/v0, and the density is rho pi l^2. The output is in the
same units (length unit "l", time unit "l/v0") unless both --l-um and --v0-um-s are given:
positions are then written in um and times in s (the experiment: l ~ 20 um, v0 ~ 240 um/s).

Defaults: B = {_DEFAULTS.B:g}, rho pi l^2 = {_DEFAULTS.rho_pi_l2:g}, no hard core,
B_hc = {_DEFAULTS.B_hc:g}, D = 0, a {_DEFAULTS.box:g} l periodic box,
{_DEFAULTS.n_particles} rollers, t_max = {_DEFAULTS.t_max:g}, output every
{_DEFAULTS.dt_out:g}, rollers placed outside every hard core (or interaction disc), the fast
engine. Example (the paper's strong-repulsion study, log-sampled):

  rollers simulate -o b100.parquet --B 100 --rho-pi-l2 1.17 --n-particles 1000 \\
      --t-max 1e4 --points-per-decade 20
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` subcommand."""
    parser = subparsers.add_parser(
        "simulate",
        help="simulate rollers among random posts (fast or reference engine)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "-o", "--output", required=True, metavar="FILE", help="output table (.parquet)"
    )
    model = parser.add_argument_group("model (reduced units: lengths in l, times in l/v0)")
    model.add_argument(
        "--B",
        type=float,
        default=_DEFAULTS.B,
        metavar="B_L_V0",
        help=f"repulsion strength B l/v0, dimensionless ({_DEFAULTS.B:g})",
    )
    model.add_argument(
        "--rho-pi-l2",
        type=float,
        default=_DEFAULTS.rho_pi_l2,
        metavar="PHI",
        help=f"obstacle density rho pi l^2, dimensionless ({_DEFAULTS.rho_pi_l2:g})",
    )
    model.add_argument(
        "--b",
        type=float,
        default=None,
        metavar="B_OVER_L",
        help="hard-core (post) radius b in units of l, <= 1 (default: no hard core)",
    )
    model.add_argument(
        "--B-hc",
        type=float,
        default=_DEFAULTS.B_hc,
        metavar="BHC_L_V0",
        help=f"hard-core strength B_hc l/v0, dimensionless ({_DEFAULTS.B_hc:g})",
    )
    model.add_argument(
        "--D",
        type=float,
        default=0.0,
        metavar="D_L_V0",
        help="rotational noise D l/v0, dimensionless (0)",
    )
    model.add_argument(
        "--box",
        type=float,
        default=_DEFAULTS.box,
        metavar="L",
        help=f"periodic box side in l ({_DEFAULTS.box:g})",
    )
    run = parser.add_argument_group("ensemble and sampling")
    run.add_argument(
        "--n-particles",
        type=int,
        default=_DEFAULTS.n_particles,
        metavar="N",
        help=f"rollers per realisation ({_DEFAULTS.n_particles})",
    )
    run.add_argument(
        "--n-realizations",
        type=int,
        default=1,
        metavar="N",
        help="independent obstacle draws (1)",
    )
    run.add_argument(
        "--t-max",
        type=float,
        default=_DEFAULTS.t_max,
        metavar="T",
        help=f"duration in l/v0 ({_DEFAULTS.t_max:g})",
    )
    run.add_argument(
        "--dt-out",
        type=float,
        default=None,
        metavar="DT",
        help=f"uniform output step in l/v0 (default {_DEFAULTS.dt_out:g})",
    )
    run.add_argument(
        "--points-per-decade",
        type=int,
        default=None,
        metavar="N",
        help="log-spaced output times instead, N per decade",
    )
    run.add_argument(
        "--log-t-min",
        type=float,
        default=_DEFAULTS.log_t_min,
        metavar="T",
        help=f"first log-spaced output time in l/v0 ({_DEFAULTS.log_t_min:g})",
    )
    run.add_argument(
        "--placement",
        choices=("outside", "anywhere"),
        default="outside",
        help="start outside every hard core / interaction disc (outside), or anywhere",
    )
    run.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (0)")
    engine = parser.add_argument_group("engine")
    engine.add_argument(
        "--engine",
        choices=ENGINES,
        default="fast",
        help="fast (exact flights, adaptive steps) or reference (the paper's Euler scheme)",
    )
    engine.add_argument(
        "--tol",
        type=float,
        default=_DEFAULTS.tol,
        metavar="TOL",
        help=f"fast engine: step tolerance, dimensionless, at most 1e-3 ({_DEFAULTS.tol:g})",
    )
    engine.add_argument(
        "--noise-dt",
        type=float,
        default=_DEFAULTS.noise_dt,
        metavar="DT",
        help=f"time step of the rotational noise in l/v0 ({_DEFAULTS.noise_dt:g})",
    )
    engine.add_argument(
        "--dt-scale",
        type=float,
        default=1.0,
        metavar="F",
        help="reference engine: factor on the paper's step (1)",
    )
    engine.add_argument(
        "--threads", type=int, default=None, metavar="N", help="numba threads (all cores)"
    )
    units = parser.add_argument_group("physical output units (give both)")
    units.add_argument(
        "--l-um", type=float, default=None, metavar="UM", help="interaction range l in um"
    )
    units.add_argument(
        "--v0-um-s", type=float, default=None, metavar="UM_S", help="roller speed v0 in um/s"
    )
    add_quiet_flag(parser, dest="no_progress")
    parser.set_defaults(func=_main)


def params_from_args(args: argparse.Namespace) -> SimParams:
    """The :class:`SimParams` described by parsed command-line arguments."""
    dt_out = args.dt_out
    if dt_out is None and args.points_per_decade is None:
        dt_out = _DEFAULTS.dt_out
    values = {
        "B": args.B,
        "rho_pi_l2": args.rho_pi_l2,
        "b": args.b,
        "B_hc": args.B_hc,
        "D": args.D,
        "box": args.box,
        "n_particles": args.n_particles,
        "n_realizations": args.n_realizations,
        "t_max": args.t_max,
        "dt_out": dt_out,
        "points_per_decade": args.points_per_decade,
        "log_t_min": args.log_t_min,
        "placement": args.placement,
        "seed": args.seed,
        "tol": args.tol,
        "noise_dt": args.noise_dt,
        "dt_scale": args.dt_scale,
        # the time-origin-averaged MSD is not part of a trajectory table: sweeps only
        "msd_dt": None,
        "msd_points": _DEFAULTS.msd_points,
    }
    assert set(values) == {f.name for f in dataclasses.fields(SimParams)}
    return SimParams(**values)


def _main(args: argparse.Namespace) -> int:
    if not str(args.output).lower().endswith(".parquet"):
        raise InputError(f"{args.output}: the output table must end in .parquet")
    if (args.l_um is None) != (args.v0_um_s is None):
        raise InputError("give both --l-um and --v0-um-s for physical units, or neither")
    if args.l_um is not None:
        check_positive("--l-um", args.l_um)
        check_positive("--v0-um-s", args.v0_um_s)
    check_output_path(args.output, what="-o")
    from rollers.analysis import write_table
    from rollers.simulate import simulate, to_physical_units

    params = params_from_args(args)
    table = simulate(
        params,
        engine=args.engine,
        progress=not args.no_progress and sys.stderr.isatty(),
        threads=args.threads,
    )
    if args.l_um is not None:
        table = to_physical_units(table, args.l_um, args.v0_um_s)
    write_table(table, args.output)
    print(
        f"simulated {table['particle'].nunique()} rollers, {table['frame'].nunique()} frames "
        f"-> {args.output} ({table.attrs['length_unit']}, {table.attrs['time_unit']})"
    )
    return 0
