"""The run report: one self-contained HTML page plus the same numbers in ``summary.json``.

The page embeds every figure as a base64 PNG (no side files: it can be mailed or archived
alone), lists every measured number with its error and unit, the parameters used and the
versions of the software that produced them. It has no external resources and no
JavaScript dependency; a few lines of inline script only record, for the browser test,
how many figures decoded.
"""

from __future__ import annotations

import base64
import html
import importlib.metadata
import io
import math
import os
import platform
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rollers.core import __version__, atomic_outputs
from rollers.core.jsonio import dumps_json

#: Packages whose versions the report lists.
SOFTWARE = (
    "numpy",
    "scipy",
    "pandas",
    "pyarrow",
    "matplotlib",
    "scikit-image",
    "trackpy",
    "opencv-python-headless",
    "tifffile",
    "numba",
)


@dataclass(frozen=True)
class Number:
    """One reported number.

    Attributes
    ----------
    acquisition : str
        Movie it belongs to ("all" for across-density results).
    key : str
        Machine name, as in summary.json (e.g. ``"v0"``).
    label : str
        What a reader sees (e.g. ``"typical speed v0"``).
    value : float
        The number (NaN if it could not be measured).
    error : float or None
        One standard deviation (or the stated uncertainty), None if not defined.
    unit : str
        Its unit ("" for dimensionless).
    note : str
        How it was obtained, shown as a tooltip and in summary.json.
    """

    acquisition: str
    key: str
    label: str
    value: float
    error: float | None
    unit: str
    note: str = ""


@dataclass(frozen=True)
class ReportFigure:
    """A figure of the report: PNG bytes plus its title and caption."""

    section: str
    title: str
    caption: str
    png: bytes
    wide: bool = False


@dataclass
class ReportContent:
    """Everything the report shows."""

    title: str
    numbers: list[Number] = field(default_factory=list)
    figures: list[ReportFigure] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    stages: list[dict[str, Any]] = field(default_factory=list)
    description: str = ""
    command: str = ""
    warnings: list[str] = field(default_factory=list)


def figure_png(figure: Any, dpi: int = 110) -> bytes:
    """Render a matplotlib Figure to PNG bytes and close it (frees its memory)."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(figure)
    return buffer.getvalue()


def software_versions() -> dict[str, str]:
    """Versions of Python, the toolkit and the libraries it uses."""
    versions = {"python": platform.python_version(), "rollers": __version__}
    for name in SOFTWARE:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    versions["platform"] = platform.platform()
    return versions


def write_report(content: ReportContent, out_dir: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Write ``report.html`` and ``summary.json`` into ``out_dir``, atomically.

    Parameters
    ----------
    content : ReportContent
        Numbers, figures, parameters and stage records.
    out_dir : path-like
        Destination folder (created if missing).

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        Paths of the HTML page and of the JSON summary.
    """
    out = Path(out_dir)
    versions = software_versions()
    generated = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    html_path = out / "report.html"
    json_path = out / "summary.json"
    # The page and its JSON twin appear together: never a new summary beside an old page.
    with atomic_outputs(json_path, html_path) as (json_tmp, html_tmp):
        json_tmp.write_text(dumps_json(summary_dict(content, versions, generated), indent=1) + "\n")
        html_tmp.write_text(render_html(content, versions, generated), encoding="utf-8")
    return html_path, json_path


def summary_dict(
    content: ReportContent, versions: Mapping[str, str], generated: str
) -> dict[str, Any]:
    """The JSON twin of the report: numbers grouped by acquisition, plus provenance."""
    by_acquisition: dict[str, dict[str, Any]] = {}
    for number in content.numbers:
        by_acquisition.setdefault(number.acquisition, {})[number.key] = {
            "value": _finite_or_none(number.value),
            "error": _finite_or_none(number.error),
            "unit": number.unit,
            "label": number.label,
            "note": number.note,
        }
    return {
        "title": content.title,
        "generated": generated,
        "command": content.command,
        "results": by_acquisition,
        "parameters": content.parameters,
        "stages": content.stages,
        "warnings": content.warnings,
        "figures": [
            {"section": f.section, "title": f.title, "caption": f.caption} for f in content.figures
        ],
        "versions": dict(versions),
    }


def render_html(content: ReportContent, versions: Mapping[str, str], generated: str) -> str:
    """The report page as one HTML string (figures inlined as base64 PNG)."""
    body = [
        f"<h1>{_e(content.title)}</h1>",
        f'<p class="meta">Generated {_e(generated)} by rollers {_e(__version__)}'
        + (f" &middot; <code>{_e(content.command)}</code>" if content.command else "")
        + "</p>",
    ]
    if content.description:
        body.append(f"<p>{_e(content.description)}</p>")
    body.append(_contents(content))
    if content.warnings:
        items = "".join(f"<li>{_e(w)}</li>" for w in content.warnings)
        body.append(f'<section id="warnings"><h2>Warnings</h2><ul>{items}</ul></section>')
    body.append(_numbers_table(content.numbers))
    body.append(_figures(content.figures))
    body.append(_parameters(content.parameters))
    body.append(_stages(content.stages))
    body.append(_versions(versions))
    return _PAGE.format(title=_e(content.title), style=_STYLE, body="\n".join(body), script=_SCRIPT)


def _contents(content: ReportContent) -> str:
    sections = [("numbers", "Numbers")]
    sections += [(_slug(s), s) for s in _unique(f.section for f in content.figures)]
    sections += [("parameters", "Parameters"), ("stages", "Stages"), ("versions", "Software")]
    links = " &middot; ".join(f'<a href="#{a}">{_e(t)}</a>' for a, t in sections)
    return f'<nav class="toc">{links}</nav>'


def _numbers_table(numbers: Sequence[Number]) -> str:
    """One row per quantity, one column per movie (value and error), then the global ones."""
    movies = _unique(n.acquisition for n in numbers if n.acquisition != "all")
    keys = _unique(n.key for n in numbers if n.acquisition != "all")
    cell = {(n.acquisition, n.key): n for n in numbers}
    head = "".join(f"<th>{_e(m)}</th>" for m in movies)
    rows = []
    for key in keys:
        first = next(n for n in numbers if n.key == key and n.acquisition != "all")
        cells = "".join(_cell(cell.get((m, key))) for m in movies)
        rows.append(
            f'<tr title="{_e(first.note)}"><td>{_e(first.label)}</td><td><code>{_e(key)}</code>'
            f"</td><td>{_e(first.unit)}</td>{cells}</tr>"
        )
    for n in (n for n in numbers if n.acquisition == "all"):
        rows.append(
            f'<tr class="global" title="{_e(n.note)}"><td>{_e(n.label)}</td>'
            f"<td><code>{_e(n.key)}</code></td><td>{_e(n.unit)}</td>"
            f"{_cell(n, colspan=max(1, len(movies)))}</tr>"
        )
    return (
        '<section id="numbers"><h2>Numbers</h2>'
        "<p>Every measured number with its error (one standard deviation, or the stated "
        "uncertainty) and unit, one column per movie; hover a row for how it was obtained. "
        "The same numbers are in <code>summary.json</code>.</p>"
        '<table id="numbers-table"><thead><tr><th>quantity</th><th>key</th><th>unit</th>'
        f"{head}</tr></thead><tbody>" + "".join(rows) + "</tbody></table></section>"
    )


def _cell(number: Number | None, colspan: int = 1) -> str:
    span = f' colspan="{colspan}"' if colspan > 1 else ""
    if number is None:
        return f"<td class=num{span}>&ndash;</td>"
    shown = _fmt(number.value)
    error = "" if shown == "&ndash;" or number.error is None else f" {_fmt_error(number.error)}"
    error = "" if error.strip() == "&ndash;" else error
    return f'<td class=num data-value="{_e(number.value)}"{span}>{shown}{error}</td>'


def _figures(figures: Sequence[ReportFigure]) -> str:
    parts = []
    for section in _unique(f.section for f in figures):
        parts.append(f'<section id="{_slug(section)}" class="figures"><h2>{_e(section)}</h2>')
        for figure in (f for f in figures if f.section == section):
            data = base64.b64encode(figure.png).decode("ascii")
            parts.append(
                f"<figure{' class=wide' if figure.wide else ''}>"
                f'<img class="report-figure" alt="{_e(figure.title)}" '
                f'src="data:image/png;base64,{data}"><figcaption><b>{_e(figure.title)}.</b> '
                f"{_e(figure.caption)}</figcaption></figure>"
            )
        parts.append("</section>")
    return "\n".join(parts)


def _parameters(parameters: Mapping[str, Any]) -> str:
    text = dumps_json(parameters, indent=1)
    return (
        '<section id="parameters"><h2>Parameters</h2>'
        "<p>The experiment description as read and resolved (paths, units converted to "
        f"um, s and Hz), plus the settings of each stage.</p><pre>{_e(text)}</pre></section>"
    )


def _stages(stages: Sequence[Mapping[str, Any]]) -> str:
    rows = "".join(
        f"<tr><td>{_e(s.get('stage', ''))}</td><td>{_e(s.get('label', ''))}</td>"
        f"<td>{'cached' if s.get('cached') else 'computed'}</td>"
        f"<td class=num>{_fmt(s.get('seconds', math.nan))}</td>"
        f"<td><code>{_e(str(s.get('key', ''))[:16])}</code></td></tr>"
        for s in stages
    )
    return (
        '<section id="stages"><h2>Stages</h2><table><thead><tr><th>stage</th><th>movie</th>'
        "<th>status</th><th>seconds</th><th>cache key</th></tr></thead><tbody>"
        f"{rows}</tbody></table></section>"
    )


def _versions(versions: Mapping[str, str]) -> str:
    rows = "".join(f"<tr><td>{_e(k)}</td><td>{_e(v)}</td></tr>" for k, v in versions.items())
    return (
        '<section id="versions"><h2>Software</h2><table><tbody>'
        f"{rows}</tbody></table><p class=meta>Python executable: "
        f"<code>{_e(sys.executable)}</code></p></section>"
    )


def _fmt(value: Any) -> str:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return _e(str(value))
    if not math.isfinite(number):
        return "&ndash;"
    return f"{number:.4g}"


def _fmt_error(error: float | None) -> str:
    if error is None or not math.isfinite(float(error)):
        return "&ndash;"
    return f"&plusmn; {float(error):.2g}"


def _finite_or_none(value: float | None) -> float | None:
    if value is None:
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def _unique(items: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(items))


def _slug(text: str) -> str:
    return "fig-" + "".join(c if c.isalnum() else "-" for c in text.lower()).strip("-")


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>{style}</style>
</head>
<body>
{body}
<div id="render-check" hidden></div>
<script>{script}</script>
</body>
</html>
"""

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 1100px;
       margin: 1.5em auto; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
.meta { color: #666; font-size: 0.9em; }
nav.toc { margin: 1em 0; font-size: 0.95em; }
table { border-collapse: collapse; font-size: 0.92em; }
th, td { border: 1px solid #ddd; padding: 0.25em 0.6em; text-align: left; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tbody tr:nth-child(even) { background: #fafafa; }
tr.global td { background: #eef4fb; }
figure { display: inline-block; vertical-align: top; margin: 0.6em; max-width: 520px; }
figure.wide { max-width: 1000px; display: block; }
figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.88em; color: #333; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.82em; }
#warnings { background: #fff6e0; padding: 0.2em 1em; border-left: 4px solid #e0a000; }
"""

# Records, for the headless-browser test, how many figures the browser actually decoded.
_SCRIPT = """
window.addEventListener('load', function () {
  var images = document.querySelectorAll('img.report-figure');
  var decoded = 0;
  images.forEach(function (img) { if (img.complete && img.naturalWidth > 0) decoded++; });
  var rows = document.querySelectorAll('#numbers-table td[data-value]').length;
  var check = document.getElementById('render-check');
  check.setAttribute('data-figures', String(images.length));
  check.setAttribute('data-decoded', String(decoded));
  check.setAttribute('data-numbers', String(rows));
});
"""
