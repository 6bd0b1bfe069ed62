"""The stage cache: keys, partial reruns, and a run killed midway then restarted.

The stages here are light stand-ins (they sleep and write small files) so that the cache
logic is tested in seconds, independent of tracking and segmentation; the real stages
are exercised end to end by tests/test_pipeline_demo.py.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import tifffile

from rollers.experiment import load_experiment
from rollers.pipeline.cache import StageCache, StageSpec, fingerprint, read_manifest
from rollers.pipeline.runner import Stages, run_experiment

FAKE_STAGES = textwrap.dedent(
    """
    import json, os, time
    from pathlib import Path

    def _pause():
        time.sleep(float(os.environ.get("FAKE_STAGE_SECONDS", "0")))

    def track(acquisition, folder, progress=True):
        _pause()
        (folder / "tracks.parquet").write_text(json.dumps(acquisition.detection))
        return {"n": 1}

    def segment(acquisition, folder, progress=True):
        _pause()
        (folder / "lattice.parquet").write_text("posts")
        return {}

    def analyze(acquisition, track_folder, segment_folder, folder, settings, progress=True):
        _pause()
        text = (Path(track_folder) / "tracks.parquet").read_text()
        (folder / "summary.json").write_text(json.dumps({"from": text}))
        return {}

    def compare(acquisition, analyze_folder, folder, settings, progress=True):
        _pause()
        (folder / "compare.json").write_text(json.dumps(settings))
        return {}

    def report(experiment, per_movie, out, records, command="", progress=True):
        html = Path(out) / "report.html"
        html.write_text("<html>" + ",".join(sorted(per_movie)) + "</html>")
        summary = Path(out) / "summary.json"
        summary.write_text(json.dumps({"movies": sorted(per_movie)}))
        return html, summary
    """
)


def _fake_stages(folder: Path) -> Stages:
    path = folder / "fake_stages.py"
    path.write_text(FAKE_STAGES)
    namespace: dict = {}
    exec(compile(FAKE_STAGES, str(path), "exec"), namespace)
    return Stages(
        track=namespace["track"],
        segment=namespace["segment"],
        analyze=namespace["analyze"],
        compare=namespace["compare"],
        report=namespace["report"],
    )


def _experiment(folder: Path, diameter: int = 5, n_movies: int = 2) -> Path:
    body = (
        "[camera]\npixel_size = 1.0\nfps = 100\n[sample]\nroller_radius = 2.4\npost_radius = 10\n"
    )
    for index in range(n_movies):
        movie = folder / f"m{index}.tif"
        if not movie.exists():
            tifffile.imwrite(movie, np.full((3, 8, 8), index, np.uint8), photometric="minisblack")
        body += f'[[movie]]\npath = "m{index}.tif"\n'
        body += f"[movie.detection]\ndiameter = {diameter if index == 0 else 5}\n"
    path = folder / "exp.toml"
    path.write_text(body)
    return path


def _load(path: Path):
    return load_experiment(
        path, detection_signature=lambda **k: None, segmentation_signature=lambda **k: None
    )


def test_stage_key_depends_on_inputs_params_and_version():
    base = StageSpec("track", "m0", {"movie": {"sha": "a"}}, {"fps": 100.0}, "1")
    assert base.key == StageSpec("track", "m0", {"movie": {"sha": "a"}}, {"fps": 100.0}, "1").key
    for other in (
        StageSpec("track", "m0", {"movie": {"sha": "b"}}, {"fps": 100.0}, "1"),
        StageSpec("track", "m0", {"movie": {"sha": "a"}}, {"fps": 101.0}, "1"),
        StageSpec("track", "m0", {"movie": {"sha": "a"}}, {"fps": 100.0}, "2"),
    ):
        assert other.key != base.key


def test_fingerprint_sees_content_changes(tmp_path):
    path = tmp_path / "f.bin"
    path.write_bytes(b"a" * 100)
    first = fingerprint(path)
    path.write_bytes(b"b" * 100)
    assert fingerprint(path)["sha"] != first["sha"]
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "0.png").write_bytes(b"x")
    assert fingerprint(frames)["n_files"] == 1


def test_failed_stage_leaves_no_output(tmp_path):
    cache = StageCache(tmp_path / "cache")
    spec = StageSpec("track", "m0", {}, {}, "1")

    def broken(folder):
        (folder / "half.parquet").write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        cache.run(spec, broken)
    assert cache.lookup(spec) is None
    assert list((tmp_path / "cache").iterdir()) == []


def test_rerun_recomputes_only_what_depends_on_a_change(tmp_path):
    stages = _fake_stages(tmp_path)
    out = tmp_path / "out"
    first = run_experiment(_load(_experiment(tmp_path)), out, stages=stages, log=lambda s: None)
    assert len(first.computed) == 8  # 2 movies x (track, segment, analyze, compare)
    again = run_experiment(_load(_experiment(tmp_path)), out, stages=stages, log=lambda s: None)
    assert again.computed == []
    changed = run_experiment(
        _load(_experiment(tmp_path, diameter=7)), out, stages=stages, log=lambda s: None
    )
    recomputed = {(s.spec.stage, s.spec.label) for s in changed.computed}
    assert recomputed == {("track", "m0"), ("analyze", "m0"), ("compare", "m0")}
    resourced = run_experiment(
        _load(_experiment(tmp_path, diameter=7)),
        out,
        stages=stages,
        log=lambda s: None,
        compare_source="simulate",
    )
    assert {s.spec.stage for s in resourced.computed} == {"compare"}
    assert first.report.read_text() == "<html>m0,m1</html>"


def _finished_manifests(cache: Path) -> list[Path]:
    """Manifests of the stages that finished: a SIGKILL can land after a stage wrote its
    manifest into its .tmp- folder and before the rename that publishes it; such a stage
    did not finish and is recomputed."""
    if not cache.exists():
        return []
    return [p for p in cache.glob("*/manifest.json") if not p.parent.name.startswith(".tmp-")]


def test_killed_run_restarts_without_redoing_finished_stages(tmp_path):
    stages_file = tmp_path / "fake_stages.py"
    stages_file.write_text(FAKE_STAGES)
    experiment = _experiment(tmp_path)
    out = tmp_path / "out"
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        import fake_stages as f
        from rollers.experiment import load_experiment
        from rollers.pipeline.runner import Stages, run_experiment
        exp = load_experiment({str(experiment)!r}, detection_signature=lambda **k: None,
                              segmentation_signature=lambda **k: None)
        stages = Stages(track=f.track, segment=f.segment, analyze=f.analyze,
                        compare=f.compare, report=f.report)
        run_experiment(exp, {str(out)!r}, stages=stages)
        """
    )
    env = {**os.environ, "FAKE_STAGE_SECONDS": "0.7"}
    process = subprocess.Popen(
        [sys.executable, "-c", script],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    cache = out / "cache"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if len(_finished_manifests(cache)) >= 3:
                break
            time.sleep(0.05)
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL
    assert not (out / "report.html").exists(), "the run was killed too late to test anything"
    finished_before = {
        p.parent.name: read_manifest(p.parent)["finished"] for p in _finished_manifests(cache)
    }
    assert 3 <= len(finished_before) < 8
    # Every final folder is complete: the killed stage can only have left a .tmp- folder.
    for folder in cache.iterdir():
        assert folder.name.startswith(".tmp-") or (folder / "manifest.json").is_file()

    lines: list[str] = []
    result = run_experiment(_load(experiment), out, stages=_fake_stages(tmp_path), log=lines.append)
    assert {s.spec.folder_name for s in result.stages if s.cached} == set(finished_before)
    assert len(result.computed) == 8 - len(finished_before)
    for name, stamp in finished_before.items():
        assert read_manifest(cache / name)["finished"] == stamp
    assert not list(cache.glob(".tmp-*"))
    assert json.loads(result.summary.read_text()) == {"movies": ["m0", "m1"]}
    assert any("cached" in line for line in lines)
