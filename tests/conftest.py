"""Fixtures shared by the test modules (test modules never import each other)."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from rollers.core.jsonio import loads_json_strict

CHROMIUM_MISSING = (
    "chromium is not installed (Debian: apt-get install -y chromium); "
    "scripts/test.sh installs it when run as root"
)


class HeadlessChromium:
    """A headless Chromium run with the flags that work in containers and CI."""

    def __init__(self, executable: str) -> None:
        self.executable = executable

    def run(self, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
        """Run the browser once (fresh profile) with ``args``; never raises on failure."""
        profile = tempfile.mkdtemp(prefix="chromium-profile-")
        try:
            return subprocess.run(
                [
                    self.executable,
                    "--headless",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-quic",
                    "--no-first-run",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    f"--user-data-dir={profile}",
                    *args,
                ],
                capture_output=True,
                text=True,
                timeout=timeout,
                check=False,
            )
        finally:
            shutil.rmtree(profile, ignore_errors=True)

    def render_check(self, html_path: Path) -> dict[str, int]:
        """What the browser decoded of a report: figures present, figures decoded, rows of
        the numbers table (the report's ``render-check`` element, filled by its script)."""
        result = self.run("--dump-dom", Path(html_path).resolve().as_uri())
        match = re.search(r'<div id="render-check"[^>]*>', result.stdout)
        assert match, f"no render-check in the DOM: {result.stderr[-500:]}"
        found = dict(re.findall(r'data-(\w+)="(\d+)"', match.group(0)))
        return {k: int(v) for k, v in found.items()}


@pytest.fixture(scope="session")
def chromium() -> HeadlessChromium:
    """The headless browser; the test is skipped where none is installed."""
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        pytest.skip(CHROMIUM_MISSING)
    return HeadlessChromium(executable)


def _strict_json_files(folder: Path) -> int:
    """Parse every ``*.json`` file and the toolkit's JSON metadata of every Parquet file
    under ``folder`` with a strict parser (no NaN/Infinity); return how many were read."""
    import pyarrow.parquet as pq

    checked = 0
    for path in sorted(Path(folder).rglob("*.json")):
        loads_json_strict(path.read_text())
        checked += 1
    for path in sorted(Path(folder).rglob("*.parquet")):
        for key, value in (pq.read_schema(path).metadata or {}).items():
            if key.startswith(b"rollers"):
                loads_json_strict(value.decode())
                checked += 1
    return checked


@pytest.fixture
def strict_json_files():
    """``check(folder) -> count``: every JSON document under ``folder`` parses strictly."""
    return _strict_json_files


@pytest.fixture(scope="session")
def load_script():
    """A loader of a repository script (``benchmarks/``, ``scripts/``) as a module, without
    making those folders packages: ``load_script(path)``."""

    def load(path: Path):
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
