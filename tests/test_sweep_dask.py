"""Sweeps on Dask: an interrupted sweep resumes without recomputing, and an external
scheduler on loopback gives the same results as the default local cluster.

The task is a cheap seeded persistent random walk (exact MSD known, docs/design.md section 3)
that logs its start and end into a file, so that the tests can count how often each task
ran. Worker processes import it from this module (tests/ is put on PYTHONPATH).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rollers.simulate.sweep import (
    collect_results,
    expand_tasks,
    load_config,
    read_result,
    run_sweep,
)

TESTS_DIR = Path(__file__).resolve().parent
REPO = TESTS_DIR.parent
N_TASKS = 10


def logged_walk(params):
    """Seeded discrete persistent walk of ``n_walkers``; MSD over ``n_steps`` steps."""
    log = Path(params["log"])
    with open(log, "a") as handle:
        handle.write(f"start {params['seed']} {os.getpid()}\n")
    time.sleep(float(params.get("sleep", 0.0)))
    rng = np.random.default_rng(int(params["seed"]))
    n_walkers, n_steps, diffusivity = int(params["n_walkers"]), 200, float(params["D"])
    theta = np.cumsum(rng.normal(0.0, np.sqrt(2 * diffusivity), (n_walkers, n_steps)), axis=1)
    x = np.cumsum(np.cos(theta), axis=1)
    y = np.cumsum(np.sin(theta), axis=1)
    msd = (x**2 + y**2).mean(axis=0)
    curves = pd.DataFrame({"t": np.arange(1, n_steps + 1, dtype=float), "msd": msd})
    with open(log, "a") as handle:
        handle.write(f"end {params['seed']} {os.getpid()}\n")
    return curves, {"msd_last": float(msd[-1]), "seed": int(params["seed"])}


def _config_text(log: Path, sleep: float) -> str:
    seeds = ", ".join(str(s) for s in range(N_TASKS))
    return f"""
[sweep]
name = "walk"
task = "test_sweep_dask:logged_walk"
[params]
n_walkers = 50
D = 0.1
sleep = {sleep}
log = "{log}"
[grid]
seed = [{seeds}]
"""


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS_DIR), env.get("PYTHONPATH", "")])
    return env


def _log_lines(log: Path) -> list[tuple[str, int]]:
    if not log.exists():
        return []
    return [(w[0], int(w[1])) for w in (line.split() for line in log.read_text().splitlines())]


@pytest.fixture(scope="module")
def tests_on_path():
    # Local-cluster workers are spawned processes: they need tests/ on their path too.
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("PYTHONPATH", _env()["PYTHONPATH"])
        patch.syspath_prepend(str(TESTS_DIR))
        yield


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory, tests_on_path):
    """A sweep on the default local cluster, killed midway and resumed (shared by tests)."""
    tmp_path = tmp_path_factory.mktemp("local")
    log, out = tmp_path / "runs.log", tmp_path / "out"
    config = tmp_path / "walk.toml"
    config.write_text(_config_text(log, sleep=0.5))
    command = [sys.executable, "-m", "rollers", "sweep", str(config), "--out", str(out)]
    process = subprocess.Popen(
        [*command, "--no-progress"], env=_env(), cwd=REPO, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 120
        while len(list(out.glob("[!.]*.parquet"))) < 3 and time.monotonic() < deadline:
            assert process.poll() is None, "the sweep ended before it could be killed"
            time.sleep(0.05)
    finally:
        # SIGKILL the sweep and its local-cluster workers (its own process group).
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    finished_first = {p.name: p.read_bytes() for p in out.glob("[!.]*.parquet")}
    assert 3 <= len(finished_first) < N_TASKS
    lines_first = len(_log_lines(log))
    journal = out / "journal.log"
    journal_first = journal.read_text().splitlines() if journal.exists() else []
    # A result damaged after the fact and a leftover temporary file must not survive.
    damaged = sorted(finished_first)[0]
    (out / damaged).write_bytes(finished_first[damaged][:100])
    (out / f".{damaged}.junk.part.parquet").write_bytes(b"partial")

    report = run_sweep(config, out, progress=False)
    return {
        "config": config,
        "out": out,
        "log": log,
        "report": report,
        "finished_first": finished_first,
        "damaged": damaged,
        "lines_first": lines_first,
        "journal_first": journal_first,
    }


def test_killed_sweep_resumes_without_running_a_finished_task_twice(local_sweep):
    config, out, log = local_sweep["config"], local_sweep["out"], local_sweep["log"]
    report, damaged = local_sweep["report"], local_sweep["damaged"]
    finished_first, lines_first = local_sweep["finished_first"], local_sweep["lines_first"]
    tasks = expand_tasks(load_config(config))
    seed_of = {t.task_id: t.params["seed"] for t in tasks}
    assert report.complete and not report.failed
    assert report.n_skipped == len(finished_first) - 1
    assert report.n_run == N_TASKS - report.n_skipped
    second_run = _log_lines(log)[lines_first:]
    started_again = {seed for kind, seed in second_run if kind == "start"}
    kept = {name for name in finished_first if name != damaged}
    assert started_again.isdisjoint({seed_of[name.removesuffix(".parquet")] for name in kept})
    assert [kind for kind, _ in second_run].count("start") == report.n_run
    # Finished files are untouched; every file is a valid result of its own task.
    for name in kept:
        assert (out / name).read_bytes() == finished_first[name]
    for task in tasks:
        curves = read_result(out / f"{task.task_id}.parquet")
        assert curves.attrs["task_id"] == task.task_id
        assert curves.attrs["summary"]["seed"] == task.params["seed"]
    assert not list(out.glob(".*.part.*"))
    assert (out / f"{damaged}.damaged").exists()
    written = [line.split()[2] for line in (out / "journal.log").read_text().splitlines()]
    # The kill can fall between a result's rename and its journal line: what the journal
    # held then, plus one line for every task the second run wrote (not the kept ones).
    before = [line.split()[2] for line in local_sweep["journal_first"]]
    assert all(before.count(ident) <= 1 for ident in seed_of)
    counts = {ident: written.count(ident) for ident in seed_of}
    rerun = {ident: f"{ident}.parquet" not in kept for ident in seed_of}
    assert counts == {i: before.count(i) + rerun[i] for i in seed_of}
    assert counts[damaged.removesuffix(".parquet")] >= 1
    # A further run finds nothing to do.
    again = run_sweep(config, out, progress=False)
    assert again.n_run == 0 and again.n_skipped == N_TASKS


def _wait_for(path: Path, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} did not appear"
        time.sleep(0.1)


TINY_REAL = {
    "sweep": {"name": "tiny"},
    "params": {"B": 5.0, "box": 20.0, "n_particles": 8, "n_realizations": 2},
    "grid": {"rho_pi_l2": [0.5, 2.0], "t_max": [20.0], "points_per_decade": [10]},
}


@pytest.fixture(scope="module")
def external_cluster(tmp_path_factory, tests_on_path):
    """``dask scheduler`` + ``dask worker`` (2 processes, 1 thread) on 127.0.0.1."""
    tmp_path = tmp_path_factory.mktemp("external")
    dask = Path(sys.executable).with_name("dask")
    scheduler_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard", "--scheduler-file", str(scheduler_file)]
    threads = ["--nthreads", "1"]
    quiet = {"env": _env(), "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0", *common], **quiet
    )
    worker = None
    try:
        _wait_for(scheduler_file)
        worker = subprocess.Popen(
            [str(dask), "worker", "--host", "127.0.0.1", "--nworkers", "2", *threads, *common],
            **quiet,
        )
        yield json.loads(scheduler_file.read_text())["address"]
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
        for process in (worker, scheduler):
            if process is not None:
                process.wait(timeout=60)


def test_external_scheduler_on_loopback_gives_the_local_results(
    local_sweep, external_cluster, tmp_path
):
    assert external_cluster.startswith("tcp://127.0.0.1:")
    lines_before = len(_log_lines(local_sweep["log"]))
    remote = run_sweep(
        local_sweep["config"], tmp_path / "remote", scheduler=external_cluster, progress=False
    )
    assert remote.complete and remote.task_ids == local_sweep["report"].task_ids
    local_curves, local_summary = collect_results(local_sweep["out"])
    remote_curves, remote_summary = collect_results(tmp_path / "remote")
    pd.testing.assert_frame_equal(local_curves, remote_curves)
    columns = [c for c in local_summary if c != "wall_time_s"]
    pd.testing.assert_frame_equal(local_summary[columns], remote_summary[columns])
    # The remote run really ran every task, on the external workers' own processes.
    remote_runs = _log_lines(local_sweep["log"])[lines_before:]
    assert [kind for kind, _ in remote_runs].count("end") == N_TASKS


def test_default_task_runs_the_simulator_through_the_analysis(external_cluster, tmp_path):
    from rollers.simulate.sweep.tasks import simulate_and_analyse

    report = run_sweep(TINY_REAL, tmp_path, scheduler=external_cluster, progress=False)
    assert report.complete and report.n_run == 2
    curves, summaries = collect_results(tmp_path)
    assert {"t", "msd", "msd_sem", "alpha", "alpha_sem", "n"} <= set(curves)
    assert (summaries["summary.n_particles"] == 16).all()
    assert (summaries["summary.error_blocks"] == "realizations").all()
    # Unit speed: |r(t) - r(0)| <= t, with equality until the first turn (t << 1/B).
    assert (curves["msd"] <= curves["t"] ** 2 * (1 + 1e-9)).all()
    early = curves[curves["t"] <= 0.02]
    assert len(early) >= 8 and (early["msd"] >= 0.99 * early["t"] ** 2).all()
    # The task is deterministic: a worker process gives what this process gives.
    task = expand_tasks(load_config(TINY_REAL))[1]
    here, _ = simulate_and_analyse(task.params)
    there = read_result(tmp_path / f"{task.task_id}.parquet")
    there.attrs = {}
    pd.testing.assert_frame_equal(here, there)
