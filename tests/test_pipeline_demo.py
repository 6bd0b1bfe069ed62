"""The bundled demo end to end through the command line, as the README runs it.

``rollers run data/demo/experiment.toml --out DIR`` must finish, print the report's path
last, recover the demo's known parameters (data/demo/truth.json) and, run again, take
every stage from the cache.
"""

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "data" / "demo" / "experiment.toml"


def _rollers(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rollers", *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    return out, _rollers("run", str(DEMO), "--out", str(out), "--quiet")


def test_demo_runs_and_prints_the_report_path(demo_run):
    out, result = demo_run
    assert result.returncode == 0, result.stderr[-2000:]
    report = Path(result.stdout.strip().splitlines()[-1])
    assert report == (out / "report.html").resolve() and report.is_file()
    assert (out / "summary.json").is_file()


def test_demo_recovers_the_known_parameters(demo_run):
    out, _ = demo_run
    truth = json.loads((DEMO.parent / "truth.json").read_text())
    results = json.loads((out / "summary.json").read_text())["results"]
    alphas = []
    for movie in truth["movies"]:
        measured = results[movie["name"]]
        v0 = measured["v0"]["value"]
        assert v0 == pytest.approx(movie["v0_um_s"], rel=0.03)
        # A 230 um field holds 27 to 149 posts: counting errors of a few posts.
        assert measured["rho_pi_b2"]["value"] == pytest.approx(movie["rho_pi_b2"], rel=0.15)
        alphas.append((measured["alpha"]["value"], measured["alpha"]["error"]))
    # alpha falls as the density rises, within the errors the report gives: on these 3 s
    # movies alpha at rho pi b^2 = 0.9 is +- 1 (a few localised rollers), so its order
    # against 0.45 is a coin toss (0.416 +- 0.29 vs 0.419 +- 1.0 with the measured defaults).
    for (high, high_sd), (low, low_sd) in itertools.pairwise(alphas):
        assert low < high + 2 * math.hypot(high_sd, low_sd), alphas
    assert alphas[0][0] > alphas[1][0] and alphas[0][0] > alphas[2][0], alphas
    # rho_c pi b^2 in the report is a formula of the TOML's a and b, not a measurement:
    # critical_density is tested against the percolation of the roller's centre instead
    # (test_percolation_void.py).


def test_demo_report_has_every_figure(demo_run):
    out, _ = demo_run
    summary = json.loads((out / "summary.json").read_text())
    titles = [f["title"] for f in summary["figures"]]
    for expected in ("Fig. 2a", "Fig. 2b", "Fig. 2c", "Fig. 2d", "Fig. 1e"):
        assert any(expected in t for t in titles), expected
    assert sum("beside the model" in t for t in titles) == 3


def test_demo_report_renders_in_a_browser(demo_run, chromium):
    out, _ = demo_run
    summary = json.loads((out / "summary.json").read_text())
    check = chromium.render_check(out / "report.html")
    assert check["figures"] == check["decoded"] == len(summary["figures"])
    n_numbers = sum(len(v) for v in summary["results"].values())
    assert check["numbers"] == n_numbers


def test_demo_outputs_are_strict_json(demo_run, strict_json_files):
    """summary.json, the stage manifests and results, the tables' metadata: no NaN token."""
    out, _ = demo_run
    assert strict_json_files(out) >= 10


def test_demo_rerun_takes_everything_from_the_cache(demo_run):
    out, _ = demo_run
    result = _rollers("run", str(DEMO), "--out", str(out), "--quiet")
    assert result.returncode == 0, result.stderr[-2000:]
    assert "0 stage(s) computed, 12 from cache" in result.stderr


@pytest.mark.slow
def test_demo_killed_midway_resumes_with_the_real_stages(tmp_path):
    import signal
    import time

    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "rollers", "run", str(DEMO), "--out", str(out), "--quiet"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not list(out.glob("cache/segment-*/manifest.json")):
            time.sleep(0.2)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=60)
    done = {p.parent.name for p in out.glob("cache/*/manifest.json")}
    assert done and not (out / "report.html").exists()
    result = _rollers("run", str(DEMO), "--out", str(out), "--quiet")
    assert result.returncode == 0, result.stderr[-2000:]
    log = (out / "run.log").read_text()
    for name in done:
        assert f"cached ({name})" in log
    assert not list(out.glob("cache/.tmp-*"))
    assert json.loads((out / "summary.json").read_text())["results"]
