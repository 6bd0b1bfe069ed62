"""The wheel: one top-level name, every subpackage, the bundled data, and working commands.

The repository's folders install as one namespace (``[tool.setuptools.package-dir]`` with
an explicit ``packages`` list). Here the wheel is built from a copy of the sources,
installed into a fresh virtual environment that sees the third-party dependencies of the
test environment but not its editable ``rollers`` (a ``.pth`` line adds the test
environment's site-packages; its own ``.pth`` files, among them the editable finder, are
not processed from there), and used from a folder outside the repository, as a new user
would after ``pip install .``. Building, installing, ``rollers --help`` and loading every
bundled study run in the default suite (~15 s); the two ``rollers compare`` runs from the
installed wheel (the bundled reference, then a missing one) are slow tests. The one-line
error and the flags it names are also checked in-process (``test_compare_model.py``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _subpackages() -> set[str]:
    """Every folder holding an ``__init__.py`` under the mapped folders, as dotted names."""
    found = set()
    for package, folder in SETUPTOOLS["package-dir"].items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            parts = init.parent.relative_to(base).parts
            if any(p.startswith(".") or p == "__pycache__" for p in parts):
                continue
            found.add(".".join([package, *parts]))
    return found


def _folder_of(package: str) -> Path:
    mapped = max((p for p in SETUPTOOLS["package-dir"] if package.startswith(p)), key=len)
    rest = package[len(mapped) :].lstrip(".").split(".") if package != mapped else []
    return ROOT / SETUPTOOLS["package-dir"][mapped] / Path(*rest)


def test_every_subpackage_is_in_the_packages_list():
    listed = set(SETUPTOOLS["packages"])
    found = _subpackages()
    assert found - listed == set(), "add these to [tool.setuptools] packages in pyproject.toml"
    # Besides the packages, only data folders (no Python) may be listed.
    for package in listed - found:
        folder = _folder_of(package)
        assert folder.is_dir() and not list(folder.glob("*.py")), package


def _setuptools_version() -> tuple[int, ...]:
    try:
        import setuptools
    except ImportError:
        return (0,)
    return tuple(int(p) for p in setuptools.__version__.split(".")[:2] if p.isdigit())


def _run(*args, **kwargs) -> subprocess.CompletedProcess:
    done = subprocess.run(args, capture_output=True, text=True, timeout=300, **kwargs)
    assert done.returncode == 0, f"{args}:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    return done


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel built (offline, no build isolation) from a copy of the sources."""
    if _setuptools_version() < (77,):
        pytest.skip("building the wheel needs setuptools >= 77 (pip install -e '.[test]')")
    source = tmp_path_factory.mktemp("source")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", ".*")
    for folder in set(SETUPTOOLS["package-dir"].values()):
        shutil.copytree(ROOT / folder, source / folder, ignore=ignore)
    out = tmp_path_factory.mktemp("wheel")
    _run(
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "--no-deps",
        "--no-build-isolation",
        "--no-index",
        "--quiet",
        "-w",
        str(out),
        str(source),
    )
    (built,) = out.glob("rollers-*.whl")
    return built


def test_the_wheel_holds_rollers_only_with_every_package_and_the_data(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"rollers"}
    folders = {os.path.dirname(n) for n in names if n.endswith("/__init__.py")}
    assert {f.replace("/", ".") for f in folders} == _subpackages()
    demo = sorted(p.name for p in (ROOT / "data" / "demo").iterdir() if p.is_file())
    assert {f"rollers/data/demo/{name}" for name in demo} <= set(names)
    assert {f"rollers/data/reference/{s}.parquet" for s in ("fig3", "fig4", "fig5")} <= set(names)
    assert "rollers/data/demo/experiment.toml" in names


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """A fresh virtual environment holding the wheel; returns its ``bin`` folder."""
    env = tmp_path_factory.mktemp("env") / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", str(env))
    python = env / "bin" / "python"
    site = Path(
        _run(
            str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"
        ).stdout.strip()
    )
    # Third-party packages (and pip) from the test environment, our editable install not.
    (site / "test-environment.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run(
        str(python),
        "-m",
        "pip",
        "install",
        "--quiet",
        "--no-deps",
        "--no-index",
        "--ignore-installed",
        "--no-warn-script-location",
        str(wheel),
    )
    return env / "bin"


def _outside(bin_dir: Path, tmp_path: Path, *args: str, check: bool = True):
    """Run a program of the environment from ``tmp_path``, with nothing of the checkout."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    done = subprocess.run(
        [str(bin_dir / args[0]), *args[1:]],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
        env=env,
    )
    if check:
        assert done.returncode == 0, f"{args}:\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    return done


LOAD_EVERY_STUDY = """
import json, rollers
from rollers.simulate.reference_curves import list_references, load_reference
studies = list_references()
lengths = {s: len(load_reference(s, l=20.0, v0=240.0, b=10.0)) for s in studies}
print(json.dumps({"file": rollers.__file__, "version": rollers.__version__, "rows": lengths}))
"""


def test_installed_wheel_works_outside_the_checkout(installed, tmp_path):
    assert "usage: rollers" in _outside(installed, tmp_path, "rollers", "--help").stdout
    loaded = json.loads(_outside(installed, tmp_path, "python", "-c", LOAD_EVERY_STUDY).stdout)
    assert Path(loaded["file"]).is_relative_to(installed.parent)  # not the checkout
    assert loaded["version"] != "0+unknown"
    bundled = sorted(p.stem for p in (ROOT / "data" / "reference").glob("*.parquet"))
    assert sorted(loaded["rows"]) == bundled and all(loaded["rows"].values())


def _experiment(folder: Path, demo: Path, compare: list[str]) -> Path:
    """An experiment of the installed demo's movie at rho pi b^2 = 0.9 (inside the range of
    the bundled curves), with these ``[compare]`` lines."""
    toml = folder / "one.toml"
    lines = [
        "[camera]",
        'pixel_size = "1.15 um/px"',
        'fps = "100 Hz"',
        "[sample]",
        'roller_radius = "2.4 um"',
        'post_radius = "10 um"',
        "[compare]",
        *compare,
        "[[movie]]",
        'name = "rho0.90"',
        f'path = "{demo / "rho0.90.avi"}"',
        f'posts = "{demo / "rho0.90_posts.png"}"',
    ]
    toml.write_text("\n".join(lines) + "\n")
    return toml


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """The folder outside the checkout the compare tests run in (sharing one --out, so
    that tracking, segmentation and analysis are computed once)."""
    return tmp_path_factory.mktemp("outside")


@pytest.fixture(scope="module")
def demo_folder(installed, tmp_path_factory) -> Path:
    find_demo = "from rollers.core import data_path; print(data_path('demo'))"
    here = tmp_path_factory.mktemp("where")
    demo = Path(_outside(installed, here, "python", "-c", find_demo).stdout.strip())
    assert demo.is_relative_to(installed.parent)
    return demo


@pytest.mark.slow  # the whole pipeline in a fresh environment: 2 min on the shared 2 cores
def test_compare_with_the_bundled_reference_from_the_installed_wheel(
    installed, demo_folder, workdir
):
    tmp_path = workdir
    toml = _experiment(tmp_path, demo_folder, ['source = "reference"'])
    done = _outside(installed, tmp_path, "rollers", "compare", str(toml), "--out", "out", "--quiet")
    row = next(line for line in done.stdout.splitlines() if line.startswith("rho0.90"))
    assert row.split()[-1] == "reference"
    compare = next((tmp_path / "out").rglob("compare.json"))
    assert json.loads(compare.read_text())["model"]["source"] == "reference"


@pytest.mark.slow  # compiles and runs the simulator in a fresh environment: 2.5 min
def test_missing_reference_fails_in_one_line_unless_a_fallback_is_asked_for(
    installed, demo_folder, workdir
):
    """Last test of the module: it deletes the bundled reference curves of the model."""
    tmp_path = workdir
    reference = demo_folder.parent / "reference"
    from rollers.simulate.matching import REFERENCE_STUDIES

    for study in REFERENCE_STUDIES:  # every study the compare stage may match against
        (reference / f"{study}.parquet").unlink()
    cheap = ['source = "reference"', "n_particles = 20", "n_realizations = 1"]
    toml = _experiment(tmp_path, demo_folder, cheap)
    command = ["rollers", "compare", str(toml), "--out", "out", "--quiet"]
    refused = _outside(installed, tmp_path, *command, check=False)
    assert refused.returncode == 2, refused.stderr[-2000:]
    *log, line = refused.stderr.strip().splitlines()  # the stage log, then the error
    assert all(": cached (" in entry or entry.startswith("run of") for entry in log), log
    assert line.startswith("rollers compare: error:") and "no bundled reference curves" in line
    assert "--source simulate" in line and "--fallback-simulate" in line
    n_compared = len(list((tmp_path / "out").rglob("compare.json")))  # the reference run's
    assert n_compared == 1
    done = _outside(installed, tmp_path, *command, "--fallback-simulate")
    row = next(line for line in done.stdout.splitlines() if line.startswith("rho0.90"))
    assert row.split()[-1] == "simulate"
    warning = next(w for w in done.stderr.splitlines() if "warning" in w)
    assert "no bundled reference curves" in warning and "--source simulate" in warning
