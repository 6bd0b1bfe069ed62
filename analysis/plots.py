"""The paper's figures as matplotlib Figures (Agg; nothing is shown, nothing global).

Each function takes one or several curves with labels -- a mapping ``{label: data}``, a
list of ``(label, data)`` pairs, or a single ``data`` -- and returns a
:class:`matplotlib.figure.Figure`; save it with ``fig.savefig(path)``. Each also takes
``ax=`` (a matplotlib Axes, e.g. one panel of ``plt.subplots``) to draw into instead of a
new Figure, and then returns that Axes' Figure.

=====================  ====================================================================
function               figure
=====================  ====================================================================
:func:`fig2a`          speed PDFs (Fig. 2a)
:func:`fig2b`          D versus rho pi b^2 with its linear fit, VACF inset (Fig. 2b)
:func:`fig2c`          log-log MSDs with slope 2, 1, 0 guides (Fig. 2c, 3a)
:func:`fig2d`          alpha versus rho pi b^2 (Fig. 2d)
:func:`fig3b`          local exponent alpha(rho, t) at several times (Fig. 3b)
:func:`fig_alpha_t`    local exponent versus time for each curve (Figs. 4b, 5b)
:func:`fig1bd`         cluster map: the largest cluster red, the others yellow (Fig. 1b-d)
:func:`fig1e`          l_c / L versus rho pi b^2 (Fig. 1e)
:func:`fig1a`          radial density around isolated posts (Fig. 1a, bottom)
=====================  ====================================================================
"""

from __future__ import annotations

import io
from collections.abc import Mapping

import numpy as np
import pandas as pd
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from rollers.analysis.exponent import local_exponent
from rollers.analysis.kinematics import speed_pdf
from rollers.analysis.summary import unit_ratio

_SIZE = (4.8, 3.6)


def _canvas(ax, size) -> tuple[Figure, object]:
    """A new Figure and its Axes, or the caller's Axes and its Figure (``ax=``)."""
    if ax is None:
        fig = Figure(figsize=size, layout="constrained")
        return fig, fig.add_subplot()
    return ax.figure, ax


def _items(curves) -> list[tuple[str, object]]:
    if isinstance(curves, Mapping):
        return [(str(k), v) for k, v in curves.items()]
    if isinstance(curves, list) and all(
        isinstance(c, tuple) and len(c) == 2 and isinstance(c[0], str | int | float) for c in curves
    ):
        return [(str(k), v) for k, v in curves]
    return [("", curves)]


def _xy(data, xcol: str, ycol: str) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(data, pd.DataFrame):
        return data[xcol].to_numpy(dtype=float), data[ycol].to_numpy(dtype=float)
    x, y = data
    return np.asarray(x, dtype=float), np.asarray(y, dtype=float)


def _units(data, default_length="", default_time=""):
    attrs = getattr(data, "attrs", {}) or {}
    return attrs.get("length_unit", default_length), attrs.get("time_unit", default_time)


def _legend(ax, items):
    if any(label for label, _ in items):
        ax.legend(frameon=False, fontsize="small")


def fig2a(curves, v0: float | None = None, bins: int = 80, unit: str = "", *, ax=None) -> Figure:
    """Speed PDFs (Fig. 2a): tables, velocity frames or ``(centers, density)`` pairs.

    ``unit`` labels the speed axis when the curves do not carry it (tables do).
    """
    fig, ax = _canvas(ax, _SIZE)
    items = _items(curves)
    for label, data in items:
        if isinstance(data, pd.DataFrame):
            from rollers.analysis.table import physical_units

            data = physical_units(data) if "x" in data else data
            length, time = _units(data)
            unit = unit_ratio(length, time) if length else unit
            centers, density = speed_pdf(data, bins=bins)
        else:
            centers, density = _xy(data, "", "")
        ax.plot(centers, density, "o-", ms=3, lw=1, label=label or None)
    if v0 is not None:
        ax.axvline(v0, ls="--", c="0.4", lw=1)
        ax.annotate(
            f"$v_0$ = {v0:.3g} {unit}",
            (v0, ax.get_ylim()[1] * 0.92),
            ha="left",
            fontsize="small",
            xytext=(4, 0),
            textcoords="offset points",
        )
    ax.set_xlabel(f"speed $v$ ({unit})" if unit else "speed $v$")
    ax.set_ylabel("PDF")
    _legend(ax, items)
    return fig


def fig2b(density: pd.DataFrame | None = None, fit=None, vacfs=None, *, ax=None) -> Figure:
    """D versus ``rho pi b^2`` with error bars and linear fit, VACF curves in the inset.

    With ``density`` None the VACFs fill the figure (one table, no density series).
    """
    fig, ax = _canvas(ax, _SIZE)
    vacf_items = _items(vacfs) if vacfs is not None else []
    if density is not None:
        ax.errorbar(
            density["rho_pi_b2"],
            density["D"],
            yerr=density.get("D_sd"),
            fmt="o",
            capsize=2,
            label="$D = 1/t_{1/2}$",
        )
        if fit is not None:
            xs = np.linspace(0, float(density["rho_pi_b2"].max()) * 1.05, 50)
            ax.plot(
                xs,
                fit(xs),
                "k--",
                lw=1,
                label=f"{fit.intercept:.3g} + {fit.slope:.3g} $\\rho\\pi b^2$",
            )
        ax.set_xlabel(r"$\rho \pi b^2$")
        ax.set_ylabel("angular diffusivity $D$")
        ax.legend(frameon=False, fontsize="small")
        target = ax.inset_axes([0.58, 0.1, 0.38, 0.38]) if vacf_items else None
    else:
        target = ax
    if target is not None:
        for label, data in vacf_items:
            t, c = _xy(data, "t", "vacf")
            target.plot(t, c, lw=1, label=label or None)
        target.axhline(0.5, ls=":", c="0.5", lw=0.8)
        target.axhline(0, c="0.7", lw=0.5)
        time = _units(vacf_items[0][1])[1] if vacf_items else ""
        target.set_xlabel(f"$t$ ({time})" if time else "$t$", fontsize="small")
        target.set_ylabel("VACF", fontsize="small")
        if target is ax:
            _legend(ax, vacf_items)
            tmax = max(_xy(d, "t", "vacf")[0].max() for _, d in vacf_items)
            ax.set_xlim(0, min(tmax, _decay_time(vacf_items) * 6 or tmax))
    return fig


def _decay_time(items) -> float:
    longest = 0.0
    for _, data in items:
        t, c = _xy(data, "t", "vacf")
        below = np.flatnonzero(c < np.exp(-1))
        if len(below):
            longest = max(longest, float(t[below[0]]))
    return longest


def fig2c(
    curves, guides: bool = True, shade: tuple[float, float] | None = None, *, ax=None
) -> Figure:
    """Log-log MSDs with slope 2, 1 and 0 guides (Figs. 2c, 3a).

    ``curves``: MSD frames (``t``, ``msd``) or ``(t, msd)`` pairs; ``shade`` a time range
    to grey (e.g. where the windowed exponent is fitted).
    """
    fig, ax = _canvas(ax, _SIZE)
    items = _items(curves)
    ref = None
    for label, data in items:
        t, m = _xy(data, "t", "msd")
        ok = (t > 0) & (m > 0)
        ax.loglog(t[ok], m[ok], lw=1.2, label=label or None)
        if ref is None and ok.sum() > 2:
            ref = (t[ok], m[ok])
    if guides and ref is not None:
        # Dashed power laws of exponent 2, 1 and 0, each drawn below the first curve over
        # a stretch of its early, middle and late times.
        lt, lm = np.log(ref[0]), np.log(ref[1])
        for slope, where, shift in ((2, 0.15, 0.3), (1, 0.55, 0.3), (0, 0.9, 3.0)):
            centre = lt[0] + where * (lt[-1] - lt[0])
            half = 0.12 * (lt[-1] - lt[0])
            span = np.exp([centre - half, centre + half])
            level = np.exp(np.interp(centre, lt, lm)) * shift
            ax.loglog(span, level * (span / np.exp(centre)) ** slope, "k--", lw=0.8)
            ax.annotate(
                str(slope),
                (span[1], level * (span[1] / np.exp(centre)) ** slope),
                fontsize="small",
                xytext=(2, -2),
                textcoords="offset points",
            )
    if shade is not None:
        ax.axvspan(*shade, color="0.85", zorder=0)
    length, time = _units(items[0][1]) if items else ("", "")
    ax.set_xlabel(f"$t$ ({time})" if time else "$t$")
    ax.set_ylabel(rf"$\Delta r^2$ ({length}$^2$)" if length else r"$\Delta r^2$")
    _legend(ax, items)
    return fig


def fig2d(
    frame: pd.DataFrame, rho_c: float | None = None, alpha_lorentz: float = 0.66, *, ax=None
) -> Figure:
    """alpha versus ``rho pi b^2`` (columns ``rho_pi_b2``, ``alpha``, ``alpha_sd``)."""
    fig, ax = _canvas(ax, _SIZE)
    ax.errorbar(frame["rho_pi_b2"], frame["alpha"], yerr=frame.get("alpha_sd"), fmt="o", capsize=2)
    if alpha_lorentz is not None:
        ax.axhline(alpha_lorentz, ls="--", c="0.5", lw=1)
    if rho_c is not None:
        ax.axvline(rho_c, ls="--", c="k", lw=1)
    ax.set_xlabel(r"$\rho \pi b^2$")
    ax.set_ylabel(r"$\alpha$")
    ax.set_ylim(-0.05, 2.05)
    return fig


def fig3b(curves, times, window: float = 0.2, rho_c: float | None = None, *, ax=None) -> Figure:
    """Local exponent ``alpha(rho, t)`` versus density at several times (Fig. 3b).

    ``curves``: ``{rho: MSD frame or (t, msd)}``; ``times``: the times at which alpha is
    read (nearest sample).
    """
    fig, ax = _canvas(ax, _SIZE)
    items = sorted(((float(k), v) for k, v in _items(curves)), key=lambda kv: kv[0])
    rhos = np.array([k for k, _ in items])
    for when in times:
        values = []
        for _, data in items:
            t, m = _xy(data, "t", "msd")
            alpha = local_exponent(t, m, window=window)
            k = int(np.argmin(np.abs(np.log(np.maximum(t, 1e-300)) - np.log(when))))
            values.append(alpha[k])
        ax.plot(rhos, values, "o-", ms=3, label=f"t = {when:g}")
    if rho_c is not None:
        ax.axvline(rho_c, ls="--", c="k", lw=1)
    ax.set_xlabel(r"$\rho$")
    ax.set_ylabel(r"$\alpha(\rho, t)$")
    ax.legend(frameon=False, fontsize="small")
    return fig


def fig_alpha_t(curves, window: float = 0.2, theory=None, *, ax=None) -> Figure:
    """Local exponent versus time for each MSD (Figs. 4b, 5b); ``theory``: (t, alpha)."""
    fig, ax = _canvas(ax, _SIZE)
    items = _items(curves)
    for label, data in items:
        if isinstance(data, pd.DataFrame) and "alpha" in data:
            t, alpha = _xy(data, "t", "alpha")
        else:
            t, m = _xy(data, "t", "msd")
            alpha = local_exponent(t, m, window=window)
        ax.semilogx(t, alpha, lw=1.2, label=label or None)
    if theory is not None:
        ax.semilogx(*theory, "k--", lw=0.8, label="no obstacles")
    for level in (0, 1, 2):
        ax.axhline(level, c="0.8", lw=0.6, zorder=0)
    time = _units(items[0][1])[1] if items else ""
    ax.set_xlabel(f"$t$ ({time})" if time else "$t$")
    ax.set_ylabel(r"$\alpha(t) = d\log\Delta r^2 / d\log t$")
    ax.set_ylim(-0.1, 2.1)
    _legend(ax, items)
    return fig


def fig1bd(extent, obstacles=None, title: str | None = None, *, ax=None) -> Figure:
    """Cluster map (Fig. 1b-d): largest cluster in red, the others in yellow, posts grey."""
    fig, ax = _canvas(ax, (4.4, 4.4))
    labels = extent.labels
    image = np.zeros(labels.shape, dtype=np.uint8)
    image[labels > 0] = 1
    image[labels == extent.largest] = 2
    # Max-pool to about 800 pixels across so that thin tracks stay visible on screen.
    step = max(1, int(np.ceil(max(image.shape) / 800)))
    if step > 1:
        ny, nx = (-(-n // step) * step for n in image.shape)
        padded = np.zeros((ny, nx), dtype=np.uint8)
        padded[: image.shape[0], : image.shape[1]] = image
        image = padded.reshape(ny // step, step, nx // step, step).max(axis=(1, 3))
        xmin, xmax, ymin, ymax = extent.window
        window = (xmin, xmin + nx * extent.pixel, ymin, ymin + ny * extent.pixel)
    else:
        window = extent.window
    cmap = ListedColormap(["white", "#f2c200", "#d7191c"])
    ax.imshow(
        image, cmap=cmap, vmin=0, vmax=2, origin="lower", extent=window, interpolation="nearest"
    )
    xmin, xmax, ymin, ymax = extent.window
    if obstacles is not None:
        centers = np.asarray(getattr(obstacles, "centers", obstacles), dtype=float).reshape(-1, 2)
        radius = getattr(obstacles, "b", None) or getattr(obstacles, "l", None)
        inside = (
            (centers[:, 0] >= xmin)
            & (centers[:, 0] <= xmax)
            & (centers[:, 1] >= ymin)
            & (centers[:, 1] <= ymax)
        )
        if radius:
            from matplotlib.collections import EllipseCollection

            ax.add_collection(
                EllipseCollection(
                    2 * radius,
                    2 * radius,
                    0,
                    units="xy",
                    offsets=centers[inside],
                    offset_transform=ax.transData,
                    facecolors="0.55",
                    edgecolors="none",
                )
            )
        else:
            ax.plot(*centers[inside].T, ".", c="0.55", ms=2)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_title(
        title or f"$l_c/L$ = {extent.l_c_over_L:.2f} ({extent.n_components} clusters)",
        fontsize="small",
    )
    return fig


def fig1e(frame: pd.DataFrame, rho_c: float | None = None, *, ax=None) -> Figure:
    """``l_c / L`` versus ``rho pi b^2`` (columns ``rho_pi_b2``, ``l_c_over_L``)."""
    fig, ax = _canvas(ax, _SIZE)
    ax.plot(frame["rho_pi_b2"], frame["l_c_over_L"], "o-")
    if rho_c is not None:
        ax.axvline(rho_c, ls="--", c="k", lw=1)
    ax.set_xlabel(r"$\rho \pi b^2$")
    ax.set_ylabel("$l_c / L$")
    ax.set_ylim(0, 1.5)
    return fig


def fig1a(curves, l: float | None = None, *, ax=None) -> Figure:
    """Radial density ``g(r)`` around isolated posts (frames from ``radial_density``)."""
    fig, ax = _canvas(ax, _SIZE)
    items = _items(curves)
    for label, data in items:
        ax.errorbar(
            data["r"],
            data["g"],
            yerr=data.get("g_err"),
            xerr=0.5 * (data["r_hi"] - data["r_lo"]),
            fmt="o",
            ms=3,
            lw=0.8,
            label=label or None,
        )
    ax.axhline(1, c="0.6", lw=0.8)
    if l is not None and np.isfinite(l):
        ax.axvline(l, ls="--", c="k", lw=1)
        ax.annotate(
            f"$\\ell$ = {l:.3g}",
            (l, 0.1),
            xytext=(4, 0),
            textcoords="offset points",
            fontsize="small",
        )
    length = (items[0][1].attrs.get("length_unit") or "") if items else ""
    ax.set_xlabel(f"$r$ ({length})" if length else "$r$")
    ax.set_ylabel("roller density / far density")
    _legend(ax, items)
    return fig


def analysis_figures(result) -> dict[str, Figure]:
    """The figures of one :class:`analysis.summary.Analysis`, keyed by file stem."""
    figures = {
        "fig2a_speed_pdf": fig2a(
            {"": result.speed_pdf},
            v0=result.summary.get("v0"),
            unit=result.summary["units"]["speed"],
        ),
        "fig2b_vacf": fig2b(vacfs={"": result.vacf}),
        "fig2c_msd": fig2c({"": result.msd}, shade=_shade(result)),
        "fig3b_alpha_t": fig_alpha_t({"": result.alpha_t}),
    }
    if result.clusters is not None:
        figures["fig1bd_clusters"] = fig1bd(result.clusters, result.obstacles)
    if result.radial is not None:
        figures["fig1a_radial_density"] = fig1a(
            {"": result.radial}, l=result.summary.get("radial_range_l")
        )
    return figures


def _shade(result):
    windows = result.exponent.windows
    fitted = windows.dropna(subset=["alpha"])
    if fitted.empty:
        return None
    v0, b = result.summary["v0"], result.summary["alpha_windows"]["b"]
    scale = 2 * b / v0
    return float(fitted["tau_start"].min() * scale), float(fitted["tau_end"].max() * scale)


def png_bytes(fig: Figure, dpi: int = 120) -> bytes:
    """Render a figure to PNG bytes (Agg)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
