"""Issue 17 item 4: tracking on an existing Dask cluster (scheduler + 2 workers on loopback).

The cluster's tracks equal a local run's; a worker killed mid-run loses nothing; a killed
run, restarted with its chunk cache, computes only the chunks it had not written.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile
from rollers.tracking import track_movie

from rollers.core import InputError
from rollers.experiment import load_experiment
from rollers.pipeline.runner import Stages, _on_cluster, run_experiment

psutil = pytest.importorskip("psutil")
pytest.importorskip("distributed")

DETECT = {"diameter": 7, "minmass": 800, "chunk_size": 4, "progress": False}
DELAY_S = 0.4  # per chunk on the workers, so that runs can be killed midway


def _write_movie(path: Path, n_frames: int = 64, size: int = 192, n_blobs: int = 12) -> Path:
    """Blobs drawn here moving ~1 px per frame (not the project's renderer)."""
    rng = np.random.default_rng(11)
    position = rng.uniform(20, size - 20, (n_blobs, 2))
    velocity = rng.normal(0, 0.7, (n_blobs, 2))
    yy, xx = np.mgrid[0:size, 0:size]
    with tifffile.TiffWriter(path) as tiff:
        for _ in range(n_frames):
            image = np.full((size, size), 100.0)
            for y, x in position:
                image += 700 * np.exp(-((yy - y) ** 2 + (xx - x) ** 2) / (2 * 1.3**2))
            tiff.write(rng.poisson(image).astype(np.uint16), photometric="minisblack")
            position = np.clip(position + velocity, 10, size - 10)
    return path


@pytest.fixture(scope="module")
def movie(tmp_path_factory):
    return _write_movie(tmp_path_factory.mktemp("cluster") / "movie.tif")


@pytest.fixture(scope="module")
def local_tracks(movie):
    return track_movie(movie, 1.15, 188.0, processes=1, **DETECT)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` and ``dask worker --nworkers 2 --nthreads 1`` on 127.0.0.1."""
    folder = tmp_path_factory.mktemp("scheduler")
    dask = Path(sys.executable).with_name("dask")
    scheduler_file = folder / "scheduler.json"
    common = ["--no-dashboard", "--scheduler-file", str(scheduler_file)]
    threads = ["--nthreads", "1"]
    env = {**os.environ, "ROLLERS_TEST_CHUNK_DELAY_S": str(DELAY_S)}
    quiet = {"env": env, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0", *common], **quiet
    )
    workers = None
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists():
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        workers = subprocess.Popen(
            [str(dask), "worker", "--host", "127.0.0.1", "--nworkers", "2", *threads, *common],
            **quiet,
        )
        address = json.loads(scheduler_file.read_text())["address"]
        _wait_for_workers(address, 2)
        yield {"address": address, "workers": workers}
    finally:
        for process in (workers, scheduler):
            if process is not None:
                process.terminate()
        for process in (workers, scheduler):
            if process is not None:
                process.wait(timeout=60)


def _wait_for_workers(address: str, n: int, timeout: float = 90.0) -> None:
    from distributed import Client

    with Client(address, timeout="30s", set_as_default=False) as client:
        client.wait_for_workers(n, timeout=timeout)


def _chunks(folder: Path) -> list[Path]:
    return sorted(folder.glob("*/chunk-*.parquet"))


def _wait_for_chunks(folder: Path, n: int, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while len(_chunks(folder)) < n:
        assert time.monotonic() < deadline, f"fewer than {n} chunks written in {folder}"
        time.sleep(0.05)


def test_cluster_gives_the_local_tracks(movie, local_tracks, cluster, tmp_path):
    output = tmp_path / "tracks.parquet"
    command = [sys.executable, "-m", "rollers", "track", str(movie), "--pixel-size", "1.15"]
    command += ["--fps", "188", "--diameter", "7", "--minmass", "800", "--no-progress"]
    command += ["--scheduler", cluster["address"], "-o", str(output)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    remote = pd.read_parquet(output)
    columns = ["frame", "particle", "x", "y"]
    assert len(local_tracks) > 500
    pd.testing.assert_frame_equal(
        remote[columns].reset_index(drop=True), local_tracks[columns].reset_index(drop=True)
    )
    assert not Path(f"{output}.chunks").exists()  # the default chunk cache is removed


def test_worker_killed_mid_run_loses_nothing(movie, local_tracks, cluster, tmp_path):
    cache = tmp_path / "chunks"
    result = {}

    def run() -> None:
        result["tracks"] = track_movie(
            movie, 1.15, 188.0, scheduler=cluster["address"], chunk_cache=cache, **DETECT
        )

    thread = threading.Thread(target=run)
    thread.start()
    _wait_for_chunks(cache, 3)
    workers = [
        p
        for p in psutil.Process(cluster["workers"].pid).children(recursive=True)
        if "spawn" in " ".join(p.cmdline())
    ]
    assert len(workers) >= 2, [p.cmdline() for p in workers]
    workers[0].send_signal(signal.SIGKILL)
    thread.join(timeout=600)
    assert not thread.is_alive()
    assert len(_chunks(cache)) == 16
    pd.testing.assert_frame_equal(result["tracks"], local_tracks)
    _wait_for_workers(cluster["address"], 2)  # the nanny restarted it, for the next test


def test_killed_run_recomputes_only_missing_chunks(movie, local_tracks, cluster, tmp_path):
    cache = tmp_path / "chunks"
    code = (
        "from rollers.tracking import track_movie\n"
        f"track_movie({str(movie)!r}, 1.15, 188.0, scheduler={cluster['address']!r}, "
        f"chunk_cache={str(cache)!r}, **{DETECT!r})\n"
    )
    first = subprocess.Popen([sys.executable, "-c", code])
    try:
        _wait_for_chunks(cache, 4)
    finally:
        first.kill()
        first.wait()
    kept = {p: p.stat().st_mtime_ns for p in _chunks(cache)}
    assert 4 <= len(kept) < 16
    yielded = []
    tracks = track_movie(
        movie, 1.15, 188.0, scheduler=cluster["address"], chunk_cache=cache, **DETECT
    )
    yielded = _chunks(cache)
    assert len(yielded) == 16
    assert {p: p.stat().st_mtime_ns for p in kept} == kept  # none rewritten
    pd.testing.assert_frame_equal(tracks, local_tracks)


def test_experiment_dask_key_reaches_the_track_stage(tmp_path):
    tifffile.imwrite(tmp_path / "m.tif", np.zeros((3, 40, 50), np.uint8), photometric="minisblack")
    body = (
        'name = "t"\n[camera]\npixel_size = "1.15 um/px"\nfps = 188\n[sample]\n'
        'roller_radius = "2.4 um"\npost_radius = "10 um"\n'
        '[dask]\nscheduler = "tcp://127.0.0.1:8786"\n[[movie]]\npath = "m.tif"\n'
    )
    (tmp_path / "e.toml").write_text(body)
    experiment = load_experiment(tmp_path / "e.toml")
    assert experiment.dask == {"scheduler": "tcp://127.0.0.1:8786"}
    stages = _on_cluster(Stages(), experiment.dask["scheduler"], tmp_path)
    assert stages.track.keywords == {
        "scheduler": "tcp://127.0.0.1:8786",
        "chunk_cache": tmp_path / "cache" / "chunks",
    }
    assert _on_cluster(Stages(), None, tmp_path).track is Stages().track
    (tmp_path / "bad.toml").write_text(body.replace('"tcp://127.0.0.1:8786"', "8786"))
    with pytest.raises(InputError, match=r"dask\.scheduler"):
        load_experiment(tmp_path / "bad.toml")
    (tmp_path / "extra.toml").write_text(body.replace("[dask]\n", "[dask]\nworkers = 3\n"))
    with pytest.raises(InputError, match=r"unknown key 'dask\.workers'"):
        load_experiment(tmp_path / "extra.toml")


def test_unreachable_scheduler_is_one_line_error(movie):
    with pytest.raises(InputError, match="cannot connect"):
        track_movie(movie, 1.15, 188.0, scheduler="tcp://127.0.0.1:1", **DETECT)


def _light_segment(acquisition, folder, progress=True):
    (folder / "lattice.parquet").write_text("posts")
    return {}


def _light_analyze(acquisition, track_folder, segment_folder, folder, settings, progress=True):
    (folder / "summary.json").write_text("{}")
    return {}


def _light_report(experiment, per_movie, out, records, command="", progress=True):
    (Path(out) / "report.html").write_text("<html></html>")
    (Path(out) / "summary.json").write_text("{}")
    return Path(out) / "report.html", Path(out) / "summary.json"


def test_run_spreads_the_movies_of_an_experiment_over_the_cluster(movie, cluster, tmp_path):
    """``run_experiment(scheduler=...)``: both movies' frames detected on the workers, each
    movie's tracks those of the local run (the other stages are light stand-ins)."""

    second = _write_movie(tmp_path / "second.tif", n_frames=40, n_blobs=8)
    body = (
        '[camera]\npixel_size = "1.15 um/px"\nfps = 188\n[sample]\n'
        'roller_radius = "2.4 um"\npost_radius = "10 um"\n'
    )
    for path in (movie, second):
        body += f'[[movie]]\npath = "{path}"\n[movie.detection]\ndiameter = 7\nminmass = 800\n'
    (tmp_path / "e.toml").write_text(body)
    experiment = load_experiment(tmp_path / "e.toml")
    stages = Stages(segment=_light_segment, analyze=_light_analyze, report=_light_report)
    tracks = {}
    for where, scheduler in (("local", None), ("cluster", cluster["address"])):
        out = tmp_path / where
        run_experiment(
            experiment, out, skip_compare=True, progress=False, stages=stages, scheduler=scheduler
        )
        tracks[where] = {p.parent.name: pd.read_parquet(p) for p in out.rglob("tracks.parquet")}
    assert len(tracks["local"]) == 2
    assert sorted(tracks["cluster"]) == sorted(tracks["local"])
    for key, local in tracks["local"].items():
        assert len(local) > 200
        pd.testing.assert_frame_equal(tracks["cluster"][key], local)
    chunk_files = _chunks(tmp_path / "cluster" / "cache" / "chunks")
    assert len(chunk_files) == 4  # 64 + 40 frames in chunks of 32: detected on the cluster
