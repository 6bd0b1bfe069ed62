"""The catalogue of bad inputs (issue 14): every command and API edge, one line, nothing written.

Each :class:`Case` is one thing a careful new user tries: how its input is made, the command
(``argv``, run in-process through :func:`rollers.cli.main`) or the Python call (``call``),
the exit status (or exception) expected, a fragment of the one-line message, and the
"nothing written" check, which is automatic: the case's working folder and the shared
inputs are snapshotted before and compared after, so any new, changed or temporary file
fails the case unless it is listed in ``writes``. ``forbid`` names functions that must not
run (patched to fail), which proves that a check happens *before* the work.

A case known to be still wrong carries ``weak="why"``: it runs as a strict xfail, so the
day it is fixed the suite says so; then delete its ``weak``. The counts of the catalogue
(cases, good, weak) are what ``pytest tests/test_cli_catalogue.py -q`` prints as passed and
xfailed.

Adding cases: append to the block of your issue item, or add a block (a plain list) near
the end and list it in :data:`BLOCKS`; one block per helper keeps merges apart.
Placeholders in ``argv`` (``{movie}``, ``{work}``...) are the attributes of :class:`Inputs`.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rollers.cli import main
from rollers.core import InputError

# --------------------------------------------------------------------------- the framework


@dataclass(frozen=True)
class Case:
    """One bad input: what to build, what to run, what must come out (see module doc)."""

    name: str
    argv: tuple[str, ...] | None = None
    call: Callable[[Inputs], Any] | None = None
    build: Callable[[Inputs], None] | None = None
    status: int = 2
    error: type[BaseException] = InputError
    message: str = ""
    writes: tuple[str, ...] = ()
    forbid: tuple[str, ...] = ()
    patch: Callable[[pytest.MonkeyPatch], None] | None = None
    weak: str | None = None


@dataclass
class Inputs:
    """Paths of the shared inputs (read-only) and of the case's own working folder."""

    work: Path
    shared: Path
    movie: Path
    truth: Path
    black: Path
    black_png: Path
    trunc: Path
    empty_tif: Path
    text_tif: Path
    text_png: Path
    table: Path
    table_ms: Path
    plain_parquet: Path
    text_parquet: Path
    empty_parquet: Path
    lattice: Path
    empty_lattice: Path
    lattice_px: Path
    unwritable: Path
    extra: dict[str, Path] = field(default_factory=dict)

    def format(self, text: str) -> str:
        """Fill ``{name}`` placeholders with the paths above."""
        names = {k: str(v) for k, v in vars(self).items() if isinstance(v, Path)}
        return text.format(**names, **{k: str(v) for k, v in self.extra.items()})


FPS = 100.0
PIXEL_UM = 1.15


@pytest.fixture(scope="session")
def shared(tmp_path_factory) -> Path:
    """Every shared input, made once (a few seconds): a small movie, tables, lattices."""
    import tifffile
    from rollers.analysis import make_table, write_table
    from rollers.lattice import Lattice, save_lattice

    root = tmp_path_factory.mktemp("catalogue-inputs")
    movie = root / "movie.tif"
    code = main(
        [
            "synth",
            "-o",
            str(movie),
            "--shape",
            "64",
            "64",
            "--frames",
            "12",
            "--rollers",
            "4",
            "--pixel-size",
            str(PIXEL_UM),
            "--fps",
            str(FPS),
            "--seed",
            "3",
            "--no-progress",
        ]
    )
    assert code == 0
    tifffile.imwrite(root / "black.tif", np.zeros((10, 64, 64), np.uint16))
    import cv2

    cv2.imwrite(str(root / "black_png.png"), np.zeros((64, 64), np.uint8))
    data = movie.read_bytes()
    (root / "trunc.tif").write_bytes(data[: len(data) // 2])
    (root / "empty.tif").write_bytes(b"")
    (root / "text.tif").write_text("not a movie\n")
    (root / "text.png").write_text("not a picture\n")
    (root / "text.parquet").write_text("not a table\n")
    (root / "empty.parquet").write_bytes(b"")
    rng = np.random.default_rng(0)
    n, frames = 8, 60
    steps = rng.normal(0.0, 2.0, (n, frames, 2)).cumsum(axis=1) + rng.uniform(0, 200, (n, 1, 2))
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(n), frames),
            "frame": np.tile(np.arange(frames), n),
            "x": steps[..., 0].ravel(),
            "y": steps[..., 1].ravel(),
        }
    )
    table = make_table(raw, length_unit="um", time_unit="s", dt=1 / FPS, fps=FPS, source="test")
    write_table(table, root / "table.parquet")
    raw.to_parquet(root / "plain.parquet")  # trackpy-style: no units
    _write_unchecked(raw.assign(t=raw["frame"] * 1000.0 / FPS), table.attrs, root / "ms.parquet")
    window = (0.0, 200.0, 0.0, 200.0)
    posts = Lattice(np.array([[50.0, 50.0], [150.0, 120.0]]), l=20.0, b=10.0, window=window)
    save_lattice(
        Lattice(posts.centers, l=20.0, b=10.0, window=window, length_unit="um"),
        root / "lattice.parquet",
    )
    save_lattice(
        Lattice(np.zeros((0, 2)), l=20.0, b=10.0, window=window, length_unit="um"),
        root / "empty_lattice.parquet",
    )
    save_lattice(
        Lattice(posts.centers, l=20.0, b=10.0, window=window, length_unit="px"),
        root / "lattice_px.parquet",
    )
    return root


def _write_unchecked(frame: pd.DataFrame, attrs: dict, path: Path) -> None:
    """A Parquet table with our metadata but never validated (as another tool might write)."""
    arrow = pa.Table.from_pandas(frame, preserve_index=False)
    meta = dict(arrow.schema.metadata or {})
    meta[b"rollers"] = json.dumps(attrs).encode()
    pq.write_table(arrow.replace_schema_metadata(meta), path)


@pytest.fixture
def inputs(shared, tmp_path) -> Inputs:
    work = tmp_path / "work"
    work.mkdir()
    return Inputs(
        work=work,
        shared=shared,
        movie=shared / "movie.tif",
        truth=shared / "movie.truth.parquet",
        black=shared / "black.tif",
        black_png=shared / "black_png.png",
        trunc=shared / "trunc.tif",
        empty_tif=shared / "empty.tif",
        text_tif=shared / "text.tif",
        text_png=shared / "text.png",
        table=shared / "table.parquet",
        table_ms=shared / "ms.parquet",
        plain_parquet=shared / "plain.parquet",
        text_parquet=shared / "text.parquet",
        empty_parquet=shared / "empty.parquet",
        lattice=shared / "lattice.parquet",
        empty_lattice=shared / "empty_lattice.parquet",
        lattice_px=shared / "lattice_px.parquet",
        unwritable=Path("/sys/rollers-catalogue"),
    )


def _snapshot(*roots: Path) -> dict[str, tuple[int, str]]:
    state = {}
    for root in roots:
        for path in sorted(root.rglob("*")):
            if path.is_file():
                state[str(path)] = (
                    path.stat().st_size,
                    hashlib.sha1(path.read_bytes()).hexdigest(),
                )
            else:
                state[str(path)] = (-1, "folder")
    return state


def _allowed(path: str, case: Case, inputs: Inputs) -> bool:
    return any(path.startswith(str(inputs.work / w)) for w in case.writes)


def _forbid(monkeypatch: pytest.MonkeyPatch, target: str) -> None:
    module, _, name = target.partition(":")
    original = getattr(importlib.import_module(module), name)

    # The signature is kept: the experiment loader reads it to validate [detection] keys.
    @functools.wraps(original)
    def refuse(*args, **kwargs):
        raise AssertionError(f"{target} ran: the input should have been refused before it")

    monkeypatch.setattr(f"{module}.{name}", refuse)


def run_case(case: Case, inputs: Inputs, monkeypatch, capsys) -> None:
    """Run one case and check status, message and that nothing was written."""
    if case.build is not None:
        case.build(inputs)
    for target in case.forbid:
        _forbid(monkeypatch, target)
    if case.patch is not None:
        case.patch(monkeypatch)
    monkeypatch.chdir(inputs.work)
    before = _snapshot(inputs.work, inputs.shared)
    with warnings.catch_warnings(record=True) as printed:
        warnings.simplefilter("always")
        _run(case, inputs, capsys)
    # A warning is one more line on the user's terminal before the error.
    assert not printed, f"warnings besides the error: {[str(w.message) for w in printed]}"
    after = _snapshot(inputs.work, inputs.shared)
    changed = sorted(
        p
        for p in set(before) | set(after)
        if before.get(p) != after.get(p) and not _allowed(p, case, inputs)
    )
    assert not changed, f"written although refused: {changed}"


def _run(case: Case, inputs: Inputs, capsys) -> None:
    if case.call is not None:
        with pytest.raises(case.error) as caught:
            case.call(inputs)
        assert case.message in str(caught.value), f"message: {caught.value}"
        assert "\n" not in str(caught.value).strip()
    else:
        argv = [inputs.format(a) for a in case.argv]
        try:
            status = main(argv)
        except SystemExit as stop:  # argparse
            status = stop.code
        err = capsys.readouterr().err
        assert "Traceback" not in err, err
        assert status == case.status, f"exit {status}, stderr: {err}"
        lines = [line for line in err.splitlines() if "error:" in line or "interrupted" in line]
        assert len(lines) == 1, f"expected one error line, got: {err!r}"
        assert inputs.format(case.message) in lines[0], f"message: {lines[0]}"


# --------------------------------------------------------------------------- input makers


def _toml(body: str, name: str = "exp.toml", movie: str = "{movie}") -> Callable[[Inputs], None]:
    """An experiment TOML in the working folder: the base settings plus ``body``."""

    def build(inputs: Inputs) -> None:
        text = f"""{body}
[camera]
pixel_size = {PIXEL_UM}
fps = {FPS}
[sample]
roller_radius = 2.4
post_radius = 10
[[movie]]
name = "m"
path = "{inputs.format(movie)}"
"""
        (inputs.work / name).write_text(text)

    return build


def _raw_toml(text: str, name: str = "exp.toml") -> Callable[[Inputs], None]:
    def build(inputs: Inputs) -> None:
        (inputs.work / name).write_text(inputs.format(text))

    return build


def _sweep(params: str, grid: str = "rho_pi_l2 = [0.5, 1.0]", sweep: str = 'name = "s"'):
    text = f"[sweep]\n{sweep}\n[params]\n{params}\n[grid]\n{grid}\n"
    return _raw_toml(text, "sweep.toml")


def _mkdir(*names: str) -> Callable[[Inputs], None]:
    def build(inputs: Inputs) -> None:
        for name in names:
            (inputs.work / name).mkdir(parents=True)

    return build


def _touch(*names: str, text: str = "x") -> Callable[[Inputs], None]:
    def build(inputs: Inputs) -> None:
        for name in names:
            (inputs.work / name).parent.mkdir(parents=True, exist_ok=True)
            (inputs.work / name).write_text(text)

    return build


def _both(*builders: Callable[[Inputs], None]) -> Callable[[Inputs], None]:
    def build(inputs: Inputs) -> None:
        for builder in builders:
            builder(inputs)

    return build


def _live_lock(folder: str, name: str) -> Callable[[Inputs], None]:
    """A lock held by a live process (this one) on ``work/folder``."""

    def build(inputs: Inputs) -> None:
        target = inputs.work / folder
        target.mkdir(parents=True, exist_ok=True)
        (target / name).write_text(f"{socket.gethostname()} {os.getpid()}")

    return build


TRACK = ("track", "{movie}", "--pixel-size", str(PIXEL_UM), "--fps", str(FPS), "--no-progress")
TRACK_OUT = (*TRACK, "-o", "{work}/t.parquet")
LATTICE = ("lattice", "{movie}", "--pixel-size", str(PIXEL_UM))
LATTICE_OUT = (*LATTICE, "-o", "{work}/l.parquet")
ANALYZE = ("analyze", "{table}", "--out", "{work}/a", "--no-figures", "--bootstrap", "0")
SYNTH = ("synth", "--shape", "32", "32", "--frames", "4", "--rollers", "2", "--no-progress")
SYNTH_OUT = (*SYNTH, "-o", "{work}/s.tif")
SIMULATE = ("simulate", "--no-progress", "-o", "{work}/sim.parquet")
SIM_SMALL = (*SIMULATE, "--n-particles", "2", "--t-max", "1")
RUN = ("run", "{work}/exp.toml", "--out", "{work}/o", "--quiet")
COMPARE = ("compare", "{work}/exp.toml", "--out", "{work}/o", "--quiet")
SWEEP = ("sweep", "{work}/sweep.toml", "--out", "{work}/sw", "--no-progress")
SWEEP_PARAMS = "n_particles = 2\nt_max = 1.0"

NO_TRACK = ("rollers.tracking:track_movie",)
NO_SEGMENT = ("rollers.lattice.segmentation:segment_posts",)
NO_ANALYSIS = ("rollers.analysis.summary:analyze_table",)
NO_RENDER = ("rollers.simulate.movie:render_movie",)
NO_SIMULATION = ("rollers.simulate.run:simulate_trajectories",)
NO_CLUSTER = ("distributed:LocalCluster",)


# --------------------------------------------------------------------------- item 1: t vs frame*dt


def _ms_table(inputs: Inputs):
    from rollers.analysis import make_table

    raw = pd.DataFrame({"particle": 0, "frame": range(5), "x": np.arange(5.0), "y": 0.0})
    return make_table(raw.assign(t=raw["frame"] * 10.0), length_unit="um", time_unit="s", dt=0.01)


def _validate_ms(inputs: Inputs):
    from rollers.analysis import read_table

    return read_table(inputs.table_ms)


ITEM_1 = [
    Case("make_table t in ms, dt in s", call=_ms_table, message="disagrees with frame * dt"),
    Case(
        "read_table t disagrees with frame*dt",
        call=_validate_ms,
        message="disagrees with frame * dt",
    ),
    Case(
        "analyze table whose t disagrees with frame*dt",
        ("analyze", "{table_ms}", "--out", "{work}/a"),
        message="frame 1 * dt 0.01 s = 0.01",
        forbid=NO_ANALYSIS,
    ),
]


# --------------------------------------------------------------------------- item 6: analyze --out


def _failing_png(monkeypatch: pytest.MonkeyPatch) -> None:
    import rollers.analysis.plots as plots

    real = plots.png_bytes
    calls = []

    def png_bytes(figure, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real(figure, *args, **kwargs)

    monkeypatch.setattr(plots, "png_bytes", png_bytes)


def _earlier_analysis(inputs: Inputs) -> None:
    folder = inputs.work / "a"
    folder.mkdir()
    (folder / "summary.json").write_text("{}")
    (folder / "fig1bd_clusters.png").write_bytes(b"old")


ITEM_6 = [
    Case(
        "analyze: a figure fails to write (disk full)",
        ("analyze", "{table}", "--out", "{work}/a", "--bootstrap", "0"),
        patch=_failing_png,
        status=1,
        message="No space left on device",
    ),
    Case(
        "analyze: a figure fails over an earlier analysis (kept whole)",
        ("analyze", "{table}", "--out", "{work}/a", "--bootstrap", "0"),
        build=_earlier_analysis,
        patch=_failing_png,
        status=1,
        message="No space left on device",
    ),
    Case(
        "analyze --out holding someone else's files",
        ANALYZE,
        build=_touch("a/notes.txt"),
        message="did not write",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --out is a file",
        ANALYZE,
        build=_touch("a"),
        message="not a folder",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --out inside a file",
        ("analyze", "{table}", "--out", "{work}/f/a"),
        build=_touch("f"),
        message="is a file, not a folder",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --out . (the current folder)",
        ("analyze", "{table}", "--out", "."),
        message="give a subfolder",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --out unwritable",
        ("analyze", "{table}", "--out", "{unwritable}/a"),
        message="cannot write",
        forbid=NO_ANALYSIS,
    ),
]


# --------------------------------------------------------------------------- item 8: absurd sizes

ITEM_8 = [
    Case(
        "track --diameter 99999",
        (*TRACK_OUT, "--diameter", "99999"),
        message="does not fit in the frames",
    ),
    Case(
        "track --roller-diameter 1e6",
        (*TRACK_OUT, "--roller-diameter", "1e6"),
        message="does not fit in the frames",
    ),
    Case("track --separation 1e9", (*TRACK_OUT, "--separation", "1e9"), message="does not fit"),
    Case(
        "track --smoothing-size 99999",
        (*TRACK_OUT, "--smoothing-size", "99999"),
        message="does not fit",
    ),
    Case("track --maxsize inf", (*TRACK_OUT, "--maxsize", "inf"), message="finite"),
    Case(
        "track --search-range 1e6",
        (*TRACK_OUT, "--search-range", "1e6"),
        message="as large as the frames",
    ),
    Case(
        "track --fps 1e-6 (search range from v0)",
        (*TRACK[:-2], "1e-6", "--no-progress", "--v0", "240", "-o", "{work}/t.parquet"),
        message="as large as the frames",
    ),
    Case(
        "track --preview with --diameter 99999",
        (*TRACK, "--preview", "0", "-o", "{work}/p.png", "--diameter", "99999"),
        message="does not fit",
    ),
    Case(
        "synth --shape 100000 100000",
        ("synth", "-o", "{work}/s.tif", "--shape", "100000", "100000", "--no-progress"),
        message="GiB",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --roller-radius 1e6",
        (*SYNTH_OUT, "--roller-radius", "1e6"),
        message="does not fit",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --post-radius 1e6",
        (*SYNTH_OUT, "--post-radius", "1e6"),
        message="does not fit",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --rollers 10000000",
        (*SYNTH_OUT, "--rollers", "10000000"),
        message="holds at most",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --frames 10**9 (disk)",
        ("synth", "-o", "{work}/s.tif", "--frames", "1000000000", "--no-progress"),
        message="GiB free",
        forbid=NO_RENDER,
    ),
    Case(
        "simulate --box 1e9", (*SIMULATE, "--box", "1e9"), message="obstacles", forbid=NO_SIMULATION
    ),
    Case(
        "simulate --n-particles 10**9",
        (*SIMULATE, "--n-particles", "1000000000"),
        message="rows",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --t-max 1e12",
        (*SIMULATE, "--t-max", "1e12"),
        message="rows",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --n-realizations 10**7",
        (*SIMULATE, "--n-realizations", "10000000"),
        message="rows",
        forbid=NO_SIMULATION,
    ),
    Case(
        "lattice --post-radius-um 1e6",
        (*LATTICE_OUT, "--post-radius-um", "1e6"),
        message="larger than the image",
    ),
    Case(
        "sweep: a task of 10**12 rows",
        SWEEP,
        build=_sweep("n_particles = 1000000\nt_max = 1.0e9"),
        message="rows",
        forbid=NO_CLUSTER,
    ),
]


# --------------------------------------------------------------------------- item 9: tracebacks


def _sim_params_str(inputs: Inputs):
    from rollers.simulate import SimParams

    return SimParams(t_max="10")


def _track_none(inputs: Inputs):
    from rollers.tracking import track_movie

    return track_movie(None, PIXEL_UM, FPS)


def _track_pixel_str(inputs: Inputs):
    from rollers.tracking import track_movie

    return track_movie(inputs.movie, "abc", FPS, progress=False)


def _track_frames(frames):
    def call(inputs: Inputs):
        from rollers.tracking import track_movie

        return track_movie(inputs.movie, PIXEL_UM, FPS, frames=frames, progress=False)

    return call


def _simulate_not_params(inputs: Inputs):
    from rollers.simulate import simulate

    return simulate({"B": 5.0})


def _make_table_not_frame(inputs: Inputs):
    from rollers.analysis import make_table

    return make_table([[0, 0, 1.0, 1.0]], length_unit="um", time_unit="s", dt=1.0)


def _make_table_no_x(inputs: Inputs):
    from rollers.analysis import make_table

    return make_table(
        pd.DataFrame({"particle": [0], "frame": [0], "y": [0.0]}),
        length_unit="um",
        time_unit="s",
        dt=1.0,
    )


def _make_table_bad_unit(inputs: Inputs):
    from rollers.analysis import make_table

    raw = pd.DataFrame({"particle": [0, 0], "frame": [0, 1], "x": [0.0, 1.0], "y": [0.0, 1.0]})
    return make_table(raw, length_unit="mm", time_unit="s", dt=1.0)


def _summarize(**kwargs):
    def call(inputs: Inputs):
        from rollers.analysis import read_table, summarize

        return summarize(read_table(inputs.table), **{"n_bootstrap": 0, **kwargs})

    return call


ITEM_9_OUTPUTS = [
    Case(
        "track -o unwritable",
        (*TRACK, "-o", "{unwritable}/t.parquet"),
        message="cannot write",
        forbid=NO_TRACK,
    ),
    Case(
        "track -o is a folder",
        (*TRACK, "-o", "{work}/t.parquet"),
        build=_mkdir("t.parquet"),
        message="is a folder",
        forbid=NO_TRACK,
    ),
    Case(
        "track -o inside a file",
        (*TRACK, "-o", "{work}/f/t.parquet"),
        build=_touch("f"),
        message="is a file, not a folder",
        forbid=NO_TRACK,
    ),
    Case(
        "track --preview -o unwritable",
        (*TRACK, "--preview", "0", "-o", "{unwritable}/p.png"),
        message="cannot write",
        forbid=("rollers.tracking:annotate_frame",),
    ),
    Case(
        "lattice -o unwritable",
        (*LATTICE, "-o", "{unwritable}/l.parquet"),
        message="cannot write",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice -o is a folder",
        LATTICE_OUT,
        build=_mkdir("l.parquet"),
        message="is a folder",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --overlay unwritable",
        (*LATTICE_OUT, "--overlay", "{unwritable}/o.png"),
        message="cannot write",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --overlay is a folder",
        (*LATTICE_OUT, "--overlay", "{work}/o.png"),
        build=_mkdir("o.png"),
        message="is a folder",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --overlay = the lattice file",
        (*LATTICE, "-o", "{work}/l.json", "--overlay", "{work}/l.json"),
        message="--overlay",
        forbid=NO_SEGMENT,
    ),
    Case(
        "synth -o unwritable",
        (*SYNTH, "-o", "{unwritable}/s.tif"),
        message="cannot write",
        forbid=NO_RENDER,
    ),
    Case(
        "synth -o is a folder",
        SYNTH_OUT,
        build=_mkdir("s.tif"),
        message="is a folder",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --truth unwritable",
        (*SYNTH_OUT, "--truth", "{unwritable}/t.parquet"),
        message="cannot write",
        forbid=NO_RENDER,
    ),
    Case(
        "simulate -o unwritable",
        ("simulate", "--no-progress", "-o", "{unwritable}/s.parquet"),
        message="cannot write",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate -o is a folder",
        SIM_SMALL,
        build=_mkdir("sim.parquet"),
        message="is a folder",
        forbid=NO_SIMULATION,
    ),
    Case(
        "run --out unwritable",
        ("run", "{work}/exp.toml", "--out", "{unwritable}/o", "--quiet"),
        build=_toml(""),
        message="cannot write",
        forbid=NO_TRACK,
    ),
    Case(
        "run --out is a file",
        RUN,
        build=_both(_toml(""), _touch("o")),
        message="not a folder",
        forbid=NO_TRACK,
    ),
    Case(
        "compare --out unwritable",
        ("compare", "{work}/exp.toml", "--out", "{unwritable}/o", "--quiet"),
        build=_toml(""),
        message="cannot write",
        forbid=NO_TRACK,
    ),
    Case(
        "compare --out is a file",
        COMPARE,
        build=_both(_toml(""), _touch("o")),
        message="not a folder",
        forbid=NO_TRACK,
    ),
    Case(
        "sweep --out is a file",
        SWEEP,
        build=_both(_sweep(SWEEP_PARAMS), _touch("sw")),
        message="not a folder",
        forbid=NO_CLUSTER,
    ),
    Case(
        "sweep --out unwritable",
        ("sweep", "{work}/sweep.toml", "--out", "{unwritable}/sw"),
        build=_sweep(SWEEP_PARAMS),
        message="cannot write",
        forbid=NO_CLUSTER,
    ),
]


def _truncated_png(inputs: Inputs) -> None:
    import cv2

    picture = np.random.default_rng(0).integers(0, 255, (128, 128), np.uint8)
    ok, encoded = cv2.imencode(".png", picture)
    assert ok
    (inputs.work / "cut.png").write_bytes(encoded.tobytes()[: encoded.size // 2])


ITEM_9_PICTURES = [
    Case(
        "lattice on an all-black TIFF movie",
        ("lattice", "{black}", "--pixel-size", "1.15", "-o", "{work}/l.parquet"),
        message="uniform",
    ),
    Case(
        "lattice on an all-black PNG",
        ("lattice", "{black_png}", "--pixel-size", "1.15", "-o", "{work}/l.parquet"),
        message="uniform",
    ),
    Case(
        "lattice on a truncated TIFF",
        ("lattice", "{trunc}", "--pixel-size", "1.15", "-o", "{work}/l.parquet"),
        message="{trunc} frame",
    ),
    Case(
        "lattice on an empty file",
        ("lattice", "{empty_tif}", "--pixel-size", "1.15", "-o", "{work}/l.parquet"),
        message="empty file",
    ),
    Case(
        "lattice on a text file named .png",
        ("lattice", "{text_png}", "--pixel-size", "1.15", "-o", "{work}/l.parquet"),
        message="not a readable image",
    ),
    Case(
        "lattice on a truncated PNG",
        ("lattice", "{work}/cut.png", "--pixel-size", "1.15", "-o", "{work}/l.parquet"),
        build=_truncated_png,
        message="truncated",
    ),
    Case(
        "lattice on a text file named .tif",
        ("lattice", "{text_tif}", "--pixel-size", "1.15", "-o", "{work}/l.parquet"),
        message="not a readable TIFF",
    ),
    Case(
        "run on an all-black movie",
        RUN,
        build=_toml("", movie="{black}"),
        message="are uniform",
        writes=("o",),  # run.log records the failure; no stage output is cached
        forbid=NO_TRACK,
    ),
]

ITEM_9_ANALYZE = [
    Case(
        "analyze --seed -1",
        (*ANALYZE, "--seed", "-1"),
        message="--seed must be >= 0",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --bootstrap -1",
        (*ANALYZE[:-2], "--bootstrap", "-1"),
        message="--bootstrap",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --lag-frames 0",
        (*ANALYZE, "--lag-frames", "0"),
        message="--lag-frames",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --radius 0",
        (*ANALYZE, "--radius", "0"),
        message="--radius must be > 0",
        forbid=NO_ANALYSIS,
    ),
    Case("analyze --radius nan", (*ANALYZE, "--radius", "nan"), message="NaN", forbid=NO_ANALYSIS),
    Case(
        "analyze --post-radius -1",
        (*ANALYZE, "--post-radius", "-1"),
        message="--post-radius",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --post-radius inf",
        (*ANALYZE, "--post-radius", "inf"),
        message="finite",
        forbid=NO_ANALYSIS,
    ),
    Case("analyze --seed abc", (*ANALYZE, "--seed", "abc"), message="invalid int value"),
    Case("analyze a missing table", ("analyze", "{work}/none.parquet"), message="no such file"),
    Case(
        "analyze an empty file",
        ("analyze", "{empty_parquet}", "--out", "{work}/a"),
        message="not a readable Parquet",
    ),
    Case(
        "analyze a text file",
        ("analyze", "{text_parquet}", "--out", "{work}/a"),
        message="not a readable Parquet",
    ),
    Case(
        "analyze a table without units",
        ("analyze", "{plain_parquet}", "--out", "{work}/a"),
        message="does not say its units; give --pixel-size UM",
    ),
    Case(
        "analyze a lattice file as the table",
        ("analyze", "{lattice}", "--out", "{work}/a"),
        message="table lacks column(s) ['particle', 'frame']",
    ),
    Case(
        "analyze a movie as the table",
        ("analyze", "{movie}", "--out", "{work}/a"),
        message="unknown table format '.tif'",
    ),
    Case(
        "analyze --obstacles missing",
        (*ANALYZE, "--obstacles", "{work}/none.parquet"),
        message="no such file",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --obstacles a trajectory table",
        (*ANALYZE, "--obstacles", "{table}"),
        message="no lattice metadata",
        forbid=NO_ANALYSIS,
    ),
    Case(
        "analyze --obstacles in px, table in um",
        (*ANALYZE, "--obstacles", "{lattice_px}"),
        message="lattice is in 'px'",
        forbid=NO_ANALYSIS,
    ),
]

CAMERA = "[camera]\npixel_size = 1.15\nfps = 100\n"
CAMERA_FPS_0 = "[camera]\npixel_size = 1.15\nfps = 0\n"
SAMPLE = "[sample]\nroller_radius = 2.4\npost_radius = 10\n"
MOVIE = '[[movie]]\npath = "{movie}"\n'

ITEM_9_TOML = [
    Case(
        '[analysis] n_bootstrap = "abc"',
        RUN,
        build=_toml('[analysis]\nn_bootstrap = "abc"'),
        message="analysis.n_bootstrap must be an integer",
        forbid=NO_TRACK,
    ),
    Case(
        "[analysis] seed = -1",
        RUN,
        build=_toml("[analysis]\nseed = -1"),
        message="analysis.seed",
        forbid=NO_TRACK,
    ),
    Case(
        "[analysis] lag_frames = 0",
        RUN,
        build=_toml("[analysis]\nlag_frames = 0"),
        message="analysis.lag_frames",
        forbid=NO_TRACK,
    ),
    Case(
        "[analysis] correct_localization_error = 1",
        RUN,
        build=_toml("[analysis]\ncorrect_localization_error = 1"),
        message="true or false",
        forbid=NO_TRACK,
    ),
    Case(
        "[analysis] unknown key",
        RUN,
        build=_toml("[analysis]\nbootstrap = 3"),
        message="unknown key 'analysis.bootstrap'",
        forbid=NO_TRACK,
    ),
    Case(
        '[detection] diameter = "abc"',
        RUN,
        build=_toml('[detection]\ndiameter = "abc"'),
        message="detection.diameter must be an integer",
        forbid=NO_TRACK,
    ),
    Case(
        '[detection] percentile = "x"',
        RUN,
        build=_toml('[detection]\npercentile = "x"'),
        message="detection.percentile must be a number",
        forbid=NO_TRACK,
    ),
    Case(
        "[detection] invert = 1",
        RUN,
        build=_toml("[detection]\ninvert = 1"),
        message="true or false",
        forbid=NO_TRACK,
    ),
    Case(
        "[detection] unknown key",
        RUN,
        build=_toml("[detection]\ndiametre = 5"),
        message="unknown key 'detection.diametre'",
        forbid=NO_TRACK,
    ),
    Case(
        '[segmentation] max_rounds = "x"',
        RUN,
        build=_toml('[segmentation]\nmax_rounds = "x"'),
        message="segmentation.max_rounds must be an integer",
        forbid=NO_TRACK,
    ),
    Case(
        '[compare] source = "model"',
        RUN,
        build=_toml('[compare]\nsource = "model"'),
        message="compare.source",
        forbid=NO_TRACK,
    ),
    Case(
        '[compare] n_particles = "many"',
        RUN,
        build=_toml('[compare]\nn_particles = "many"'),
        message="compare.n_particles",
        forbid=NO_TRACK,
    ),
    Case("experiment file missing", RUN, message="no such experiment file"),
    Case(
        "experiment folder without TOML",
        ("run", "{work}", "--out", "{work}/o"),
        message="holds no .toml",
    ),
    Case(
        "experiment not TOML",
        RUN,
        build=_raw_toml("[camera\npixel_size = 1"),
        message="not valid TOML",
    ),
    Case(
        "experiment without movies",
        RUN,
        build=_raw_toml("[camera]\npixel_size = 1.15\nfps = 100\n"),
        message="at least one [[movie]]",
    ),
    Case(
        "experiment unknown top-level key",
        RUN,
        build=_toml("colour = 1"),
        message="unknown key 'colour'",
    ),
    Case(
        "experiment movie missing",
        RUN,
        build=_toml("", movie="{work}/none.tif"),
        message="movie not found",
        forbid=NO_TRACK,
    ),
    Case(
        'pixel_size = "1.15 parsec/px"',
        RUN,
        build=_raw_toml('[camera]\npixel_size = "1.15 parsec/px"\nfps = 100\n' + SAMPLE + MOVIE),
        message="is not one of",
        forbid=NO_TRACK,
    ),
    Case(
        "fps = 0",
        RUN,
        build=_raw_toml(CAMERA_FPS_0 + SAMPLE + MOVIE),
        message="fps",
        forbid=NO_TRACK,
    ),
    Case(
        "movie frames = [10, 5]",
        RUN,
        build=_raw_toml(CAMERA + SAMPLE + MOVIE + "frames = [10, 5]\n"),
        message="frames must be [start, stop]",
        forbid=NO_TRACK,
    ),
    Case(
        "missing post_radius",
        RUN,
        build=_raw_toml(CAMERA + "[sample]\nroller_radius = 2.4\n" + MOVIE),
        message="missing sample.post_radius",
        forbid=NO_TRACK,
    ),
    Case(
        "compare: TOML checked before work",
        COMPARE,
        build=_toml('[analysis]\nn_bootstrap = "abc"'),
        message="analysis.n_bootstrap",
        forbid=NO_TRACK,
    ),
]

ITEM_9_SWEEP = [
    Case(
        'sweep engine = "fastest"',
        SWEEP,
        build=_sweep(SWEEP_PARAMS + '\nengine = "fastest"'),
        message="engine must be one of",
        forbid=NO_CLUSTER,
    ),
    Case(
        "sweep --workers 0",
        (*SWEEP, "--workers", "0"),
        build=_sweep(SWEEP_PARAMS),
        message="n_workers must be >= 1",
        forbid=NO_CLUSTER,
    ),
    Case(
        'sweep t_max = "10"',
        SWEEP,
        build=_sweep('n_particles = 2\nt_max = "10"'),
        message="t_max must be a number",
        forbid=NO_CLUSTER,
    ),
    Case(
        "sweep unknown parameter",
        SWEEP,
        build=_sweep(SWEEP_PARAMS + "\nBx = 3"),
        message="unknown simulation parameter",
        forbid=NO_CLUSTER,
    ),
    Case(
        'sweep analysis n_blocks = "x"',
        SWEEP,
        build=_sweep(SWEEP_PARAMS + '\n[params.analysis]\nn_blocks = "x"'),
        message="n_blocks",
        forbid=NO_CLUSTER,
    ),
    Case(
        "sweep grid empty list",
        SWEEP,
        build=_sweep(SWEEP_PARAMS, grid="rho_pi_l2 = []"),
        message="non-empty list",
        forbid=NO_CLUSTER,
    ),
    Case(
        "sweep name with a space",
        SWEEP,
        build=_sweep(SWEEP_PARAMS, sweep='name = "a b"'),
        message="sweep.name",
        forbid=NO_CLUSTER,
    ),
    Case(
        "sweep task not importable",
        SWEEP,
        build=_sweep(SWEEP_PARAMS, sweep='name = "s"\ntask = "nowhere:fn"'),
        message="cannot import module",
        forbid=NO_CLUSTER,
    ),
    Case("sweep config missing", SWEEP, message="no such sweep config"),
    Case(
        "sweep config not TOML",
        SWEEP,
        build=_raw_toml("[sweep", "sweep.toml"),
        message="not valid TOML",
    ),
    Case(
        "sweep config unknown table",
        SWEEP,
        build=_raw_toml('[sweep]\nname = "s"\n[param]\nB = 1\n', "sweep.toml"),
        message="unknown table",
    ),
    Case(
        "sweep rho below zero",
        SWEEP,
        build=_sweep(SWEEP_PARAMS, grid="rho_pi_l2 = [-1.0]"),
        message="rho_pi_l2 must be >= 0",
        forbid=NO_CLUSTER,
    ),
]

ITEM_9_API = [
    Case(
        "SimParams(t_max='10')",
        call=_sim_params_str,
        message="SimParams.t_max must be a number, got str",
    ),
    Case("track_movie(None)", call=_track_none, message="path must be a movie file"),
    Case(
        "track_movie(pixel_size_um='abc')",
        call=_track_pixel_str,
        message="pixel_size_um must be a number",
    ),
    Case(
        "track_movie(frames=(10, 5))", call=_track_frames((10, 5)), message="need 0 <= start < stop"
    ),
    Case(
        "track_movie(frames='0:12')",
        call=_track_frames("0:12"),
        message="frames must be (start, stop)",
    ),
    Case(
        "track_movie(frames=(0, 1, 2))",
        call=_track_frames((0, 1, 2)),
        message="frames as a tuple is (start, stop)",
    ),
    Case("simulate(dict)", call=_simulate_not_params, message="params must be a SimParams"),
    Case("make_table(list)", call=_make_table_not_frame, message="must be a pandas DataFrame"),
    Case("make_table without x", call=_make_table_no_x, message="missing column(s) ['x']"),
    Case(
        "make_table length_unit mm", call=_make_table_bad_unit, message="unknown length_unit 'mm'"
    ),
    Case(
        "summarize(n_bootstrap='abc')",
        call=_summarize(n_bootstrap="abc"),
        message="n_bootstrap must be an integer",
    ),
    Case("summarize(seed=-1)", call=_summarize(seed=-1), message="seed must be an integer >= 0"),
    Case("summarize(radius=0)", call=_summarize(radius=0.0), message="radius must be > 0"),
]


# --------------------------------------------------------------------------- item 10: messages


def _segment_path(inputs: Inputs):
    from rollers.lattice.segmentation import segment_posts

    return segment_posts("file.png", PIXEL_UM)


ITEM_10 = [
    Case(
        "analyze --obstacles with an empty lattice",
        (*ANALYZE, "--obstacles", "{empty_lattice}"),
        message="{empty_lattice}: the lattice holds no posts",
        forbid=NO_ANALYSIS,
    ),
    Case(
        'segment_posts("file.png")',
        call=_segment_path,
        message="must be a 2-D array, got the path 'file.png'",
    ),
    Case(
        'summarize(obstacles="file")',
        call=_summarize(obstacles="file"),
        message="file: no such file",
    ),
    Case(
        "summarize(obstacles=empty array)",
        call=_summarize(obstacles=np.zeros((0, 2))),
        message="holds no posts",
    ),
    Case(
        "summarize(obstacles=(n, 3) array)",
        call=_summarize(obstacles=np.zeros((4, 3))),
        message="(n, 2) array",
    ),
]


# --------------------------------------------------------------------------- item 11: locks

ITEM_11 = [
    Case(
        "run on a folder another run holds",
        RUN,
        build=_both(_toml(""), _live_lock("o", ".run.lock")),
        message="another rollers run is writing here",
        forbid=NO_TRACK,
    ),
    Case(
        "compare on a folder a run holds",
        COMPARE,
        build=_both(_toml(""), _live_lock("o", ".run.lock")),
        message="another rollers run is writing here",
        forbid=NO_TRACK,
    ),
    Case(
        "sweep on a folder another sweep holds",
        SWEEP,
        build=_both(_sweep(SWEEP_PARAMS), _live_lock("sw", ".sweep.lock")),
        message="another sweep is writing here",
        forbid=NO_CLUSTER,
    ),
]


# --------------------------------------------------------------------------- item 12: minor

ITEM_12 = [
    Case(
        "lattice --interaction-range-um 0",
        (*LATTICE_OUT, "--interaction-range-um", "0"),
        message="--interaction-range-um must be > 0",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --interaction-range-um -5",
        (*LATTICE_OUT, "--interaction-range-um", "-5"),
        message="--interaction-range-um",
        forbid=NO_SEGMENT,
    ),
]


# --------------------------------------------------------------------------- the machine fails


def _disk_full(monkeypatch: pytest.MonkeyPatch) -> None:
    """pyarrow's writer fails halfway through the file, as on a full disk."""
    import pyarrow.parquet as parquet

    def write_table(table, where, *args, **kwargs):
        Path(where).write_bytes(b"PAR1 half a file")
        raise OSError(28, "No space left on device", str(where))

    monkeypatch.setattr(parquet, "write_table", write_table)


def _out_of_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    import rollers.simulate.run as run

    def simulate_trajectories(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(run, "simulate_trajectories", simulate_trajectories)


MACHINE = [
    Case(
        "simulate: disk full while writing the table",
        SIM_SMALL,
        patch=_disk_full,
        status=1,
        message="No space left on device",
    ),
    Case(
        "simulate over an earlier table: disk full (earlier kept)",
        SIM_SMALL,
        build=_touch("sim.parquet", text="earlier"),
        patch=_disk_full,
        status=1,
        message="No space left on device",
    ),
    Case(
        "lattice: disk full while writing (the overlay not written either)",
        LATTICE_OUT,
        patch=_disk_full,
        status=1,
        message="No space left on device",
    ),
    Case(
        "simulate: out of memory",
        SIM_SMALL,
        patch=_out_of_memory,
        status=1,
        message="out of memory",
    ),
]


# --------------------------------------------------------------------------- the usual mistakes

GENERAL_TRACK = [
    Case("track: no movie given", ("track",), message="required"),
    Case(
        "track a missing movie",
        ("track", "{work}/none.tif", "--pixel-size", "1", "--fps", "1", "-o", "{work}/t.parquet"),
        message="no such file",
    ),
    Case(
        "track an empty file",
        ("track", "{empty_tif}", "--pixel-size", "1", "--fps", "1", "-o", "{work}/t.parquet"),
        message="{empty_tif}",
    ),
    Case(
        "track a text file named .tif",
        ("track", "{text_tif}", "--pixel-size", "1", "--fps", "1", "-o", "{work}/t.parquet"),
        message="{text_tif}",
    ),
    Case(
        "track a table as the movie",
        ("track", "{table}", "--pixel-size", "1", "--fps", "1", "-o", "{work}/t.parquet"),
        message="{table}",
    ),
    Case(
        "track --pixel-size 0",
        ("track", "{movie}", "--pixel-size", "0", "--fps", "1", "-o", "{work}/t.parquet"),
        message="pixel_size_um must be > 0",
    ),
    Case(
        "track --pixel-size -1",
        ("track", "{movie}", "--pixel-size", "-1", "--fps", "1", "-o", "{work}/t.parquet"),
        message="must be > 0",
    ),
    Case(
        "track --pixel-size nan",
        ("track", "{movie}", "--pixel-size", "nan", "--fps", "1", "-o", "{work}/t.parquet"),
        message="NaN",
    ),
    Case(
        "track --pixel-size inf",
        ("track", "{movie}", "--pixel-size", "inf", "--fps", "1", "-o", "{work}/t.parquet"),
        message="finite",
    ),
    Case(
        "track --fps 0",
        ("track", "{movie}", "--pixel-size", "1", "--fps", "0", "-o", "{work}/t.parquet"),
        message="fps must be > 0",
    ),
    Case(
        "track --fps abc",
        ("track", "{movie}", "--pixel-size", "1", "--fps", "abc", "-o", "{work}/t.parquet"),
        message="invalid float value",
    ),
    Case(
        "track --minmass abc",
        (*TRACK_OUT, "--minmass", "abc"),
        message="--minmass must be a number or 'auto'",
    ),
    Case(
        "track --frames abc", (*TRACK_OUT, "--frames", "abc"), message="--frames must be START:STOP"
    ),
    Case(
        "track --memory -1",
        (*TRACK_OUT, "--memory", "-1"),
        message="memory must be an integer >= 0",
    ),
    Case(
        "track --min-length 0",
        (*TRACK_OUT, "--min-length", "0"),
        message="min_length must be an integer >= 1",
    ),
    Case(
        "track --processes 0",
        (*TRACK_OUT, "--processes", "0"),
        message="processes must be an integer >= 1",
    ),
    Case("track --diameter 4 (even)", (*TRACK_OUT, "--diameter", "4"), message="odd integer"),
    Case("track --v0 0", (*TRACK_OUT, "--v0", "0"), message="v0_um_s must be > 0"),
    Case("track --search-range 0", (*TRACK_OUT, "--search-range", "0"), message="must be > 0"),
    Case("track --search-range nan", (*TRACK_OUT, "--search-range", "nan"), message="NaN"),
    Case("track --separation -1", (*TRACK_OUT, "--separation", "-1"), message="separation"),
    Case("track --noise-size -1", (*TRACK_OUT, "--noise-size", "-1"), message="noise_size"),
    Case(
        "track --roller-diameter 0", (*TRACK_OUT, "--roller-diameter", "0"), message="must be > 0"
    ),
    Case("track --engine gpu", (*TRACK_OUT, "--engine", "gpu"), message="invalid choice"),
    Case(
        "track -o x.csv",
        (*TRACK, "-o", "{work}/t.csv"),
        message="written as .parquet",
        forbid=NO_TRACK,
    ),
    Case(
        "track --preview 999",
        (*TRACK, "--preview", "999", "-o", "{work}/p.png"),
        message="frame 999 outside",
    ),
    Case(
        "track --preview -o x.jpg",
        (*TRACK, "--preview", "0", "-o", "{work}/p.jpg"),
        message="written as .png",
        forbid=("rollers.tracking:annotate_frame",),
    ),
]

GENERAL_LATTICE = [
    Case("lattice: no picture given", ("lattice",), message="required"),
    Case(
        "lattice a missing picture",
        ("lattice", "{work}/none.png", "--pixel-size", "1"),
        message="no such file",
    ),
    Case(
        "lattice --pixel-size 0",
        ("lattice", "{movie}", "--pixel-size", "0", "-o", "{work}/l.parquet"),
        message="--pixel-size must be > 0",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --pixel-size nan",
        ("lattice", "{movie}", "--pixel-size", "nan", "-o", "{work}/l.parquet"),
        message="NaN",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --pixel-size inf",
        ("lattice", "{movie}", "--pixel-size", "inf", "-o", "{work}/l.parquet"),
        message="finite",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --post-radius-um 0",
        (*LATTICE_OUT, "--post-radius-um", "0"),
        message="--post-radius-um must be > 0",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --max-frames 0",
        (*LATTICE_OUT, "--max-frames", "0"),
        message="--max-frames must be >= 1",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice -o x.csv",
        (*LATTICE, "-o", "{work}/l.csv"),
        message="must end in .parquet or .json",
        forbid=NO_SEGMENT,
    ),
    Case(
        "lattice --overlay x.jpg",
        (*LATTICE_OUT, "--overlay", "{work}/o.jpg"),
        message="written as .png",
        forbid=NO_SEGMENT,
    ),
    Case("lattice --polarity grey", (*LATTICE_OUT, "--polarity", "grey"), message="invalid choice"),
    Case(
        "lattice on a trajectory table",
        ("lattice", "{table}", "--pixel-size", "1", "-o", "{work}/l.parquet"),
        message="{table}",
    ),
]

GENERAL_SYNTH = [
    Case("synth: no output", ("synth",), message="required"),
    Case(
        "synth -o x.png",
        (*SYNTH, "-o", "{work}/s.png"),
        message="the movie must end in one of",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --truth x.csv",
        (*SYNTH_OUT, "--truth", "{work}/t.csv"),
        message="written as .parquet",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --pixel-size 0",
        (*SYNTH_OUT, "--pixel-size", "0"),
        message="--pixel-size must be > 0",
        forbid=NO_RENDER,
    ),
    Case("synth --fps nan", (*SYNTH_OUT, "--fps", "nan"), message="NaN", forbid=NO_RENDER),
    Case(
        "synth --snr 0", (*SYNTH_OUT, "--snr", "0"), message="--snr must be > 0", forbid=NO_RENDER
    ),
    Case(
        "synth --exposure 2",
        (*SYNTH_OUT, "--exposure", "2"),
        message="--exposure must be in [0, 1]",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --v0 -1", (*SYNTH_OUT, "--v0", "-1"), message="--v0 must be >= 0", forbid=NO_RENDER
    ),
    Case("synth --D -1", (*SYNTH_OUT, "--D", "-1"), message="--D must be >= 0", forbid=NO_RENDER),
    Case(
        "synth --seed -1",
        (*SYNTH_OUT, "--seed", "-1"),
        message="--seed must be >= 0",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --shape 4 4",
        ("synth", "-o", "{work}/s.tif", "--shape", "4", "4"),
        message="at least 8 x 8",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --frames 1",
        (*SYNTH_OUT, "--frames", "1"),
        message="--frames must be >= 2",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --rollers 0", (*SYNTH_OUT, "--rollers", "0"), message="--rollers", forbid=NO_RENDER
    ),
    Case("synth --bit-depth 10", (*SYNTH_OUT, "--bit-depth", "10"), message="invalid choice"),
    Case(
        "synth --table missing",
        (*SYNTH_OUT, "--table", "{work}/none.parquet"),
        message="no such file",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --lattice missing",
        (*SYNTH_OUT, "--lattice", "{work}/none.parquet"),
        message="no such file",
        forbid=NO_RENDER,
    ),
    Case(
        "synth --table a text file",
        (*SYNTH_OUT, "--table", "{text_parquet}"),
        message="not a readable Parquet",
        forbid=NO_RENDER,
    ),
]

GENERAL_SIMULATE = [
    Case("simulate: no output", ("simulate",), message="required"),
    Case(
        "simulate -o x.csv",
        ("simulate", "-o", "{work}/s.csv"),
        message="must end in .parquet",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --B 0",
        (*SIM_SMALL, "--B", "0"),
        message="B (B l/v0) must be > 0",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --rho-pi-l2 -1",
        (*SIM_SMALL, "--rho-pi-l2", "-1"),
        message="must be >= 0",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --b 2",
        (*SIM_SMALL, "--b", "2"),
        message="exceeds the interaction range",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --t-max 0",
        (*SIMULATE, "--t-max", "0"),
        message="t_max must be > 0",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --t-max nan", (*SIMULATE, "--t-max", "nan"), message="NaN", forbid=NO_SIMULATION
    ),
    Case(
        "simulate --dt-out 0",
        (*SIM_SMALL, "--dt-out", "0"),
        message="dt_out must be > 0",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --dt-out 5 > t_max",
        (*SIM_SMALL, "--dt-out", "5"),
        message="exceeds t_max",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --dt-out and --points-per-decade",
        (*SIM_SMALL, "--dt-out", "0.1", "--points-per-decade", "5"),
        message="exactly one of",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --points-per-decade 0",
        (*SIM_SMALL, "--points-per-decade", "0"),
        message="points_per_decade",
        forbid=NO_SIMULATION,
    ),
    Case("simulate --box 1", (*SIM_SMALL, "--box", "1"), message="too small", forbid=NO_SIMULATION),
    Case(
        "simulate --n-particles 0",
        (*SIMULATE, "--n-particles", "0"),
        message="n_particles must be a positive integer",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --seed -1",
        (*SIM_SMALL, "--seed", "-1"),
        message="seed must be a non-negative integer",
        forbid=NO_SIMULATION,
    ),
    Case("simulate --tol nan", (*SIM_SMALL, "--tol", "nan"), message="NaN", forbid=NO_SIMULATION),
    Case(
        "simulate --threads 0",
        (*SIM_SMALL, "--threads", "0"),
        message="threads must be a positive integer",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --l-um without --v0-um-s",
        (*SIM_SMALL, "--l-um", "20"),
        message="give both --l-um and --v0-um-s",
        forbid=NO_SIMULATION,
    ),
    Case(
        "simulate --l-um 0",
        (*SIM_SMALL, "--l-um", "0", "--v0-um-s", "240"),
        message="--l-um must be > 0",
        forbid=NO_SIMULATION,
    ),
    Case("simulate --engine euler", (*SIM_SMALL, "--engine", "euler"), message="invalid choice"),
    Case(
        "simulate --placement everywhere",
        (*SIM_SMALL, "--placement", "everywhere"),
        message="invalid choice",
    ),
    Case(
        "simulate dense lattice, placement outside",
        (*SIM_SMALL, "--rho-pi-l2", "20"),
        message="placement 'outside'",
        forbid=NO_SIMULATION,
    ),
]

GENERAL_OTHER = [
    Case("rollers with no command", (), message="required"),
    Case("rollers unknown command", ("trak",), message="invalid choice"),
    Case("run: no experiment", ("run",), message="required"),
    Case("run --compare nonsense", (*RUN, "--compare", "nonsense"), message="invalid choice"),
    Case("compare --source nonsense", (*COMPARE, "--source", "nonsense"), message="invalid choice"),
    Case("sweep: no config", ("sweep",), message="required"),
    Case("sweep --workers abc", (*SWEEP, "--workers", "abc"), message="invalid int value"),
]


# --------------------------------------------------------------------------- others' blocks
# Append your block here (one list per helper or issue item) and name it in BLOCKS.


def _nan_movie(inputs: Inputs) -> None:
    import tifffile

    frames = tifffile.imread(inputs.movie).astype(np.float32)
    frames[:, 5, 5] = np.nan
    tifffile.imwrite(inputs.work / "nan.tif", frames)


def _mixed_folder(inputs: Inputs) -> None:
    import cv2

    folder = inputs.work / "frames"
    folder.mkdir()
    rng = np.random.default_rng(1)
    for k in range(30):
        shape = (64, 64) if k < 15 else (64, 60)
        cv2.imwrite(str(folder / f"frame_{k:03d}.png"), rng.integers(0, 255, shape, np.uint8))


TRACK_NEW = (*TRACK, "-o", "{work}/t.parquet")

# Items of issue 14 owned by other helpers: h15's are in H15_CASES below.
ISSUE_14_OTHERS: list[Case] = []

# One list per helper: add your cases to yours (kept apart so that merges do not collide).
TRACK_AT = ("--pixel-size", "1.15", "--fps", "100", "--no-progress", "-o", "{work}/t.parquet")


def _bare_csv(inputs: Inputs) -> None:
    frame = pd.read_parquet(inputs.plain_parquet)
    frame.to_csv(inputs.work / "tp.csv")  # as trackpy users save theirs


def _contradicting_table(inputs: Inputs) -> None:
    from rollers.analysis import from_trackpy, write_table

    frame = pd.read_parquet(inputs.plain_parquet)
    write_table(from_trackpy(frame, pixel_size=0.35, fps=24.0), inputs.work / "ours.parquet")


def _features_csv(inputs: Inputs) -> None:
    pd.read_parquet(inputs.plain_parquet).drop(columns="particle").to_csv(
        inputs.work / "features.csv", index=False
    )


def _multichannel(inputs: Inputs) -> None:
    import tifffile

    frames = tifffile.imread(inputs.movie)[:10].reshape(5, 2, 64, 64)
    tifffile.imwrite(inputs.work / "tc.ome.tif", frames, ome=True, metadata={"axes": "TCYX"})


def _z_stack(inputs: Inputs) -> None:
    import tifffile

    frames = tifffile.imread(inputs.movie)[:12].reshape(4, 3, 64, 64)
    tifffile.imwrite(inputs.work / "tz.tif", frames, imagej=True, metadata={"axes": "TZYX"})


def _camera(suffix: str) -> Callable[[Inputs], None]:
    def build(inputs: Inputs) -> None:
        (inputs.work / f"m{suffix}").write_bytes(b"\0" * 64)

    return build


def _hide(module: str) -> Callable[[pytest.MonkeyPatch], None]:
    return lambda monkeypatch: monkeypatch.setitem(sys.modules, module, None)


# h15: table readers, movie formats, tracking defaults (issue 15) and issue 14 items 3, 4,
# 5 and 10 (movie reading, empty results). Nothing tracked may be written by any of them.
H15_CASES: list[Case] = [
    Case(
        "track: one NaN pixel per frame (issue 14 item 3)",
        ("track", "{work}/nan.tif", *TRACK_AT),
        build=_nan_movie,
        message="NaN or infinite pixel(s)",
    ),
    Case(
        "track --pixel-size 1150 (nm typed for um; issue 14 item 5)",
        ("track", "{movie}", "--pixel-size", "1150", "--fps", "100", "-o", "{work}/t.parquet"),
        message="in nm? give --pixel-size in um per px (1.15 for 1150 nm)",
        forbid=("rollers.tracking.pipeline:_resolve_params",),
    ),
    Case(
        "track --roller-diameter 48 (mm for um: 10x the spots seen)",
        (*TRACK_NEW, "--roller-diameter", "48"),
        message="check --pixel-size (in um per px) and --roller-diameter",
    ),
    Case(
        "track --frames 30:10 (issue 14 item 5)",
        (*TRACK_NEW, "--frames", "30:10"),
        message="selects no frame",
        forbid=("rollers.tracking.pipeline:_resolve_params",),
    ),
    Case(
        "track --percentile 150 (issue 14 item 5)",
        (*TRACK_NEW, "--percentile", "150"),
        message="percentile must be a number in [0, 100)",
    ),
    Case(
        "track an all-black movie (issue 14 item 5)",
        ("track", "{black}", *TRACK_AT),
        message="no spot stands out in the sample frames",
    ),
    Case(
        "track an all-black movie with --diameter",
        ("track", "{black}", *TRACK_AT, "--diameter", "5"),
        message="no features found in",
    ),
    Case(
        "track --minmass above every feature",
        (*TRACK_NEW, "--minmass", "1e12"),
        message="no features found in",
    ),
    Case(
        "track --min-length longer than the movie",
        (*TRACK_NEW, "--min-length", "1000"),
        message="every track is shorter than --min-length 1000",
    ),
    Case(
        "track a folder whose frame size changes at frame 15 (issue 14 item 10)",
        ("track", "{work}/frames", *TRACK_AT),
        build=_mixed_folder,
        message="frame_015.png (frame 15): shape (64, 60)",
    ),
    Case(
        "track a truncated TIFF (issue 14 item 10)",
        ("track", "{trunc}", *TRACK_AT),
        message="truncated",
    ),
    Case(
        "track a two-channel OME-TIFF without --channel",
        ("track", "{work}/tc.ome.tif", *TRACK_AT),
        build=_multichannel,
        message="choose one with --channel 0..1",
    ),
    Case(
        "track a T x Z hyperstack without --z",
        ("track", "{work}/tz.tif", *TRACK_AT),
        build=_z_stack,
        message="choose one with --z 0..2",
    ),
    Case(
        "track a plain TIFF without --pixel-size",
        ("track", "{movie}", "--fps", "100", "--no-progress", "-o", "{work}/t.parquet"),
        message="does not record its pixel size; give --pixel-size",
    ),
    Case(
        "track a glob matching nothing",
        ("track", "{work}/none_*.png", *TRACK_AT),
        message="the pattern matches no frame file",
    ),
    *[
        Case(
            f"track a {suffix} file without its reader",
            ("track", f"{{work}}/m{suffix}", *TRACK_AT),
            build=_camera(suffix),
            patch=_hide(module),
            message=f"pip install 'rollers[{extra}]'",
        )
        for suffix, module, extra in (
            (".cine", "pims", "camera"),
            (".seq", "pims", "camera"),
            (".nd2", "nd2", "nd2"),
            (".czi", "czifile", "czi"),
        )
    ],
    Case(
        "analyze a trackpy CSV without units",
        ("analyze", "{work}/tp.csv", "--out", "{work}/a"),
        build=_bare_csv,
        message="give --pixel-size UM (positions in px, as trackpy writes them) and --fps HZ",
    ),
    Case(
        "analyze a trackpy CSV with --pixel-size only",
        ("analyze", "{work}/tp.csv", "--pixel-size", "0.35", "--out", "{work}/a"),
        build=_bare_csv,
        message="give --fps HZ, or --time-unit frame",
    ),
    Case(
        "analyze our table with a contradicting --pixel-size",
        ("analyze", "{work}/ours.parquet", "--pixel-size", "1.15", "--out", "{work}/a"),
        build=_contradicting_table,
        writes=("ours.parquet",),
        message="the table says pixel_size = 0.35, --pixel-size says 1.15",
    ),
    Case(
        "analyze features (no particle column)",
        ("analyze", "{work}/features.csv", "--pixel-size", "1", "--fps", "1", "--out", "{work}/a"),
        build=_features_csv,
        message="link them first, trackpy.link",
    ),
    Case(
        "analyze an HDF5 store without PyTables",
        ("analyze", "{work}/t.h5", "--pixel-size", "1", "--fps", "1", "--out", "{work}/a"),
        build=lambda inputs: (inputs.work / "t.h5").write_bytes(b"\x89HDF\r\n\x1a\n"),
        patch=_hide("tables"),
        message="pip install 'rollers[hdf5]'",
    ),
    Case(
        "analyze --length-unit furlong",
        ("analyze", "{table}", "--length-unit", "furlong"),
        message="invalid choice",
    ),
]

# One list per helper: add your cases to yours (kept apart so that merges do not collide).


def _noise_png(inputs: Inputs) -> None:
    import cv2

    rng = np.random.default_rng(0)
    noise = (100 + 10 * rng.normal(size=(128, 128))).clip(0, 255).astype(np.uint8)
    cv2.imwrite(str(inputs.work / "noise.png"), noise)


# post segmentation (issue 16; issue 14 item 2: an empty result said so, never silently;
# the 128^2 movie median whose posts were missed is tests/test_segment_posts.py's
# test_small_movie_median_posts_are_found_and_an_empty_picture_is_said_so)
H16_CASES: list[Case] = [
    Case(
        "lattice on a picture of noise: no posts, said why, exit 3",
        argv=("lattice", "{work}/noise.png", "--pixel-size", "1.15", "-o", "{work}/n.parquet"),
        build=_noise_png,
        status=3,
        message="no posts found in {work}/noise.png: the picture shows no two well-separated",
    ),
]
_TRACK = ("track", "{movie}", "--pixel-size", "1.15", "--fps", "100", "-o", "{work}/t.parquet")
H17_CASES: list[Case] = [  # detection speed, worker processes, Dask (issue 17)
    Case("track --processes two", (*_TRACK, "--processes", "two"), message="'auto'"),
    Case("track --precision float16", (*_TRACK, "--precision", "float16"), message="invalid"),
    Case(
        "track --scheduler nobody listening",
        (*_TRACK, "--minmass", "50", "--search-range", "5", "--scheduler", "tcp://127.0.0.1:9"),
        message="cannot connect",
    ),
    Case(
        "locate precision='half'",
        call=lambda i: __import__("rollers.tracking", fromlist=["locate"]).locate(
            np.zeros((32, 32), np.uint16), 7, precision="half"
        ),
        message="precision must be one of",
    ),
]
H18_CASES: list[Case] = []  # simulation engine and sweeps (issue 18)

BLOCKS = {
    "item 1 (t vs frame*dt)": ITEM_1,
    "item 6 (analyze --out whole)": ITEM_6,
    "item 8 (absurd sizes)": ITEM_8,
    "item 9 (outputs checked first)": ITEM_9_OUTPUTS,
    "item 9 (pictures and movies)": ITEM_9_PICTURES,
    "item 9 (analyze arguments)": ITEM_9_ANALYZE,
    "item 9 (experiment TOML)": ITEM_9_TOML,
    "item 9 (sweep config)": ITEM_9_SWEEP,
    "item 9 (Python API)": ITEM_9_API,
    "item 10 (messages)": ITEM_10,
    "item 11 (locks)": ITEM_11,
    "item 12 (minor)": ITEM_12,
    "track": GENERAL_TRACK,
    "lattice": GENERAL_LATTICE,
    "synth": GENERAL_SYNTH,
    "simulate": GENERAL_SIMULATE,
    "other commands": GENERAL_OTHER,
    "the machine fails": MACHINE,
    "h15": H15_CASES,
    "h16": H16_CASES,
    "h17": H17_CASES,
    "h18": H18_CASES,
    "issue 14, others' items": ISSUE_14_OTHERS,
}


def _params() -> list:
    params = []
    seen = set()
    for block, cases in BLOCKS.items():
        for case in cases:
            assert case.name not in seen, f"two cases named {case.name!r}"
            seen.add(case.name)
            marks = [pytest.mark.xfail(strict=True, reason=case.weak)] if case.weak else []
            params.append(pytest.param(case, id=f"{block}: {case.name}", marks=marks))
    return params


@pytest.mark.parametrize("case", _params())
def test_bad_input(case: Case, inputs: Inputs, monkeypatch, capfd):
    # capfd, not capsys: C libraries (libpng, OpenCV) write to file descriptor 2 directly.
    run_case(case, inputs, monkeypatch, capfd)


# --------------------------------------------------------------------------- what must keep working


def test_log_sampled_and_uniform_simulation_tables_pass_validation():
    from rollers.analysis import validate_table
    from rollers.simulate import SimParams, simulate

    log = simulate(
        SimParams(n_particles=2, t_max=10.0, dt_out=None, points_per_decade=5), progress=False
    )
    assert not log.attrs["uniform"] and validate_table(log) is log
    uniform = simulate(SimParams(n_particles=2, t_max=10.0, dt_out=0.1), progress=False)
    assert uniform.attrs["uniform"] and validate_table(uniform) is uniform
    # t within rounding of frame * dt (float32 storage) is accepted
    as_float32 = uniform.copy()
    as_float32["t"] = as_float32["t"].astype(np.float32).astype(np.float64)
    validate_table(as_float32)


def test_analyze_replaces_an_earlier_run_whole(inputs, capsys):
    out = inputs.work / "a"
    assert main(["analyze", str(inputs.table), "--out", str(out), "--bootstrap", "0"]) == 0
    assert any(p.suffix == ".png" for p in out.iterdir())
    assert main([*map(inputs.format, ANALYZE)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]  # no stale figure
    assert not [p for p in inputs.work.iterdir() if p.name.startswith(".")]


def test_missing_window_is_listed_as_assumed_and_units_read_well(inputs):
    from rollers.analysis import make_table, read_table, summarize

    table = read_table(inputs.table)
    assert table.attrs["window"] is None
    summary = summarize(table, n_bootstrap=0)
    assert any(note.startswith("L: no observation window") for note in summary["assumed"])
    reduced = make_table(
        table.assign(x=table["x"] / 20, y=table["y"] / 20).drop(columns="t", errors="ignore"),
        length_unit="l",
        time_unit="l/v0",
        dt=0.1,
    )
    units = summarize(reduced, n_bootstrap=0)["units"]
    assert units["speed"] == "l/(l/v0)" and units["D"] == "1/(l/v0)"


def test_frames_mean_the_same_range_in_api_cli_and_toml():
    from rollers.tracking.pipeline import frame_range

    from rollers.commands.track import _frames
    from rollers.experiment import _frames as toml_frames

    from_toml = toml_frames(Path("e.toml"), "movie[0]", [0, 12])
    assert frame_range((0, 12)) == _frames("0:12") == range(*from_toml) == range(0, 12)
    assert frame_range([0, 12]) == [0, 12]  # a list names frames one by one


def test_a_stale_run_lock_is_taken_over(tmp_path):
    from rollers.core import folder_lock

    (tmp_path / ".run.lock").write_text(f"{socket.gethostname()} 999999999")
    with folder_lock(tmp_path, what="rollers run", name=".run.lock") as lock:
        assert lock.read_text().split()[1] == str(os.getpid())
    assert not (tmp_path / ".run.lock").exists()


# --------------------------------------------------------------------------- signals (subprocesses)


def _simulating(pid: int) -> bool:
    """Whether the process has loaded the simulation engine (numba compiled, running)."""
    import psutil

    try:
        files = psutil.Process(pid).memory_maps()
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return False
    return any("numba" in m.path for m in files) and psutil.Process(pid).cpu_times().user > 3


def _default_sigint() -> None:
    """In the child before exec: SIGINT back to its default. A suite started in the
    background of a non-interactive shell (``nohup bash scripts/test.sh &``) inherits
    SIGINT ignored, and Python then keeps ignoring it (as it should: nohup's meaning)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_during_simulate_leaves_nothing(tmp_path):
    out = tmp_path / "sim.parquet"
    # The progress bar is drawn on a terminal only; here stderr is a pipe, so wait until
    # the simulation has surely started (imports and set-up take a few seconds).
    argv = [
        "simulate",
        "-o",
        str(out),
        "--n-particles",
        "2000",
        "--t-max",
        "1e6",
        "--points-per-decade",
        "5",
    ]
    process = subprocess.Popen(
        [sys.executable, "-m", "rollers", *argv],
        stderr=subprocess.PIPE,
        cwd=tmp_path,
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not _simulating(process.pid):
            time.sleep(0.2)
        assert process.poll() is None, process.stderr.read().decode(errors="replace")
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=120)
    finally:
        # A simulation that ignored the signal would run for hours after a failed test.
        if process.poll() is None:
            process.kill()
            process.communicate()  # also closes the stderr pipe (no ResourceWarning later)
    text = err.decode(errors="replace")
    assert process.returncode == 130, text
    assert "rollers simulate: interrupted" in text and "Traceback" not in text
    assert sorted(p.name for p in tmp_path.iterdir()) == []


if __name__ == "__main__":  # the counts for a report: python tests/test_cli_catalogue.py
    total = sum(len(cases) for cases in BLOCKS.values())
    weak = [(block, c) for block, cases in BLOCKS.items() for c in cases if c.weak]
    for block, cases in BLOCKS.items():
        print(f"{len(cases):4d}  {block}")
    print(f"{total} cases, {total - len(weak)} good, {len(weak)} weak")
    for block, case in weak:
        print(f"  weak: [{block}] {case.name}: {case.weak}")
