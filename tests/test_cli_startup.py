"""The command line starts fast: building the menu imports no heavy library.

``rollers --help`` and ``rollers COMMAND --help`` only build the parser; each command
imports what it needs inside the function that runs it. Checked on ``sys.modules`` in a
fresh interpreter (a timed test would flake on a loaded machine).
"""

import json
import subprocess
import sys

import pytest

HEAVY = (
    "numpy",
    "pandas",
    "scipy",
    "numba",
    "cv2",
    "matplotlib",
    "skimage",
    "trackpy",
    "pyarrow",
    "tifffile",
    "dask",
    "distributed",
    "tqdm",
)

PROBE = """
import json, sys
from rollers.cli import build_parser
build_parser()
print(json.dumps(sorted({name.split(".")[0] for name in sys.modules})))
"""


def _top_level_modules_after(code: str) -> set[str]:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    return set(json.loads(done.stdout))


def test_building_the_parser_imports_no_heavy_library():
    loaded = _top_level_modules_after(PROBE)
    assert "rollers" in loaded
    assert loaded.isdisjoint(HEAVY), sorted(loaded & set(HEAVY))


@pytest.mark.parametrize("argv", [["--help"], ["track", "--help"], ["run", "--help"]])
def test_help_exits_zero_and_names_the_command(argv):
    done = subprocess.run(
        [sys.executable, "-m", "rollers.cli", *argv],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: rollers")
    assert (argv[0] in done.stdout) if argv[0] != "--help" else ("COMMAND" in done.stdout)
