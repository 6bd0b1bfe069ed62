"""The segmentation bench's reference side: a commit's code, imported from its own folder."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "bench_segment.py"


@pytest.fixture(scope="module")
def bench(load_script):
    return load_script(SCRIPT)


@pytest.mark.skipif(
    shutil.which("git") is None or not (ROOT / ".git").exists(), reason="needs the git checkout"
)
def test_a_commit_after_the_rename_is_laid_out_as_installed_and_imported_from_there(
    bench, tmp_path
):
    folder, module = bench._extract("HEAD", tmp_path / "reference")
    assert module == "rollers.lattice.segmentation"
    assert (folder / "rollers" / "lattice" / "segmentation" / "segment.py").is_file()
    assert (folder / "rollers" / "core").is_dir()
    imported = subprocess.run(
        [sys.executable, "-c", f"import {module} as m; print(m.__file__)"],
        env={**os.environ, "PYTHONPATH": str(folder)},
        cwd=folder,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert imported.startswith(str(folder))
