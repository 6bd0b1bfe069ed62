"""The HTML report: self-contained, its JSON twin, and rendered by a real headless browser."""

import base64
import json
import re

import cv2
import numpy as np
from matplotlib.figure import Figure

from rollers.report import Number, ReportContent, ReportFigure, figure_png, write_report


def _content(n_figures: int = 3) -> ReportContent:
    figures = []
    for k in range(n_figures):
        fig = Figure(figsize=(3, 2))
        ax = fig.add_subplot()
        ax.plot(np.arange(10), np.arange(10) ** (k + 1))
        figures.append(
            ReportFigure(
                "Section A" if k < 2 else "Section B",
                f"fig {k}",
                "caption <with> & escapes",
                figure_png(fig),
            )
        )
    numbers = [
        Number("m0", "v0", "typical speed v0", 238.1, None, "um/s", "peak"),
        Number("m0", "D_half", "angular diffusivity", 1.52, 0.07, "1/s", ""),
        Number("m0", "l", "interaction range", float("nan"), None, "um", "not measured"),
    ]
    return ReportContent(
        title="test <report>",
        numbers=numbers,
        figures=figures,
        parameters={"pixel_size_um": 1.15},
        stages=[
            {"stage": "track", "label": "m0", "cached": True, "seconds": 0.1, "key": "ab" * 32}
        ],
    )


def test_report_is_self_contained_with_json_twin(tmp_path):
    html_path, json_path = write_report(_content(), tmp_path)
    html = html_path.read_text()
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(images) == 3
    assert all(base64.b64decode(i).startswith(b"\x89PNG") for i in images)
    assert "http://" not in html and "https://" not in html  # nothing fetched from outside
    assert "test &lt;report&gt;" in html and "caption &lt;with&gt; &amp; escapes" in html
    summary = json.loads(json_path.read_text())
    assert summary["results"]["m0"]["D_half"] == {
        "value": 1.52,
        "error": 0.07,
        "unit": "1/s",
        "label": "angular diffusivity",
        "note": "",
    }
    assert summary["results"]["m0"]["l"]["value"] is None  # NaN -> null, valid JSON
    assert {"python", "numpy", "trackpy", "rollers"} <= set(summary["versions"])
    assert "&plusmn; 0.07" in html


def test_report_renders_in_headless_chromium(tmp_path, chromium):
    html_path, _ = write_report(_content(4), tmp_path)
    check = chromium.render_check(html_path)
    assert check == {"figures": 4, "decoded": 4, "numbers": 3}
    shot = tmp_path / "shot.png"
    result = chromium.run("--window-size=1100,1400", f"--screenshot={shot}", html_path.as_uri())
    assert shot.is_file(), result.stderr[-500:]
    pixels = cv2.imread(str(shot), cv2.IMREAD_GRAYSCALE).astype(float)
    assert pixels.shape == (1400, 1100)
    assert pixels.std() > 10  # text, tables and plots, not a blank page
