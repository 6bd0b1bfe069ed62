"""Issue 14 item 7: `rollers track` and `rollers run` killed leave no process behind.

Each case starts the command on a movie long enough to still be detecting, waits until its
detection workers run (forkserver + 2 workers), kills the command with SIGKILL or SIGTERM
and checks that every process of its tree is gone within a few seconds. SIGTERM must also
unwind as Ctrl-C does: exit status 143, no output, no temporary folder left.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tifffile

psutil = pytest.importorskip("psutil")

ROLLERS = [sys.executable, "-m", "rollers"]


@pytest.fixture(scope="module")
def movie(tmp_path_factory) -> Path:
    """800 frames of 512^2 px with 40 bright blobs: ~20 s of detection on this machine."""
    rng = np.random.default_rng(7)
    path = tmp_path_factory.mktemp("signals") / "movie.tif"
    yy, xx = np.mgrid[0:512, 0:512]
    blobs = np.zeros((512, 512))
    for y, x in rng.uniform(10, 502, (40, 2)):
        blobs += 800 * np.exp(-((yy - y) ** 2 + (xx - x) ** 2) / 3.0)
    with tifffile.TiffWriter(path) as tiff:
        for _ in range(800):
            noisy = rng.poisson(100 + blobs).astype(np.uint16)
            tiff.write(noisy, contiguous=True, photometric="minisblack")
    return path


def _experiment(folder: Path, movie: Path) -> Path:
    toml = folder / "exp.toml"
    toml.write_text(
        'name = "kill"\n[camera]\npixel_size = "1.15 um/px"\nfps = 188\n'
        '[sample]\nroller_radius = "2.4 um"\npost_radius = "10 um"\n'
        "[detection]\nprocesses = 2\nminmass = 1000\n"
        f'[[movie]]\npath = "{movie}"\n'
    )
    return toml


def _command(kind: str, movie: Path, folder: Path) -> list[str]:
    if kind == "track":
        return [
            *ROLLERS,
            "track",
            str(movie),
            "--pixel-size",
            "1.15",
            "--fps",
            "188",
            "--processes",
            "2",
            "--minmass",
            "1000",
            "--no-progress",
            "-o",
            str(folder / "tracks.parquet"),
        ]
    return [*ROLLERS, "run", str(_experiment(folder, movie)), "--out", str(folder / "out")]


def _alive(process) -> bool:
    try:
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


@pytest.mark.parametrize("kind", ["track", "run"])
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killed_command_leaves_no_process(movie, tmp_path, kind, signum):
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    command = subprocess.Popen(
        _command(kind, movie, tmp_path),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        cwd=tmp_path,
    )
    parent = psutil.Process(command.pid)
    tree: dict[int, psutil.Process] = {}
    try:
        deadline = time.monotonic() + 120
        # forkserver + 2 workers (+ the resource tracker) under the command
        while time.monotonic() < deadline and command.poll() is None:
            children = parent.children(recursive=True)
            tree.update({c.pid: c for c in children})
            if any(_n_children(c) >= 2 for c in children):  # the forkserver's workers
                break
            time.sleep(0.2)
        assert command.poll() is None, (
            f"the command ended before its workers were seen: {command.stderr.read()[-2000:]}"
        )
        assert len(tree) >= 3, f"no detection workers seen: {[_cmdline(p) for p in tree.values()]}"
        time.sleep(0.5)
        tree.update({c.pid: c for c in parent.children(recursive=True)})
        command.send_signal(signum)
        status = command.wait(timeout=120)
        stderr = command.stderr.read().decode()[-3000:]
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(p) for p in tree.values()):
            time.sleep(0.2)
        left = [(p.pid, _cmdline(p)) for p in tree.values() if _alive(p)]
        assert not left, f"processes left after {signal.Signals(signum).name}: {left}; {stderr}"
        if signum == signal.SIGTERM:
            assert status == 128 + signal.SIGTERM, stderr
            assert "terminated" in stderr, stderr
            assert not (tmp_path / "tracks.parquet").exists()
            assert not list(tmp_path.glob("rollers_track_*")), f"temporary folder left; {stderr}"
        else:
            assert status == -signal.SIGKILL
    finally:
        for process in [parent, *tree.values()]:
            if _alive(process):
                process.kill()
        command.stderr.close()


def _n_children(process) -> int:
    try:
        return len(process.children())
    except psutil.Error:
        return 0


def _cmdline(process) -> list[str]:
    try:
        return process.cmdline()
    except psutil.Error:
        return []
