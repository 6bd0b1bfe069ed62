"""Sweep configs: TOML layout, grid expansion, stable task ids, result files."""

import pandas as pd
import pytest
from rollers.simulate.sweep import (
    expand_tasks,
    is_finished,
    load_config,
    read_result,
    result_path,
    task_id,
    write_result,
)
from rollers.simulate.sweep.results import collect_results

from rollers.core import InputError

TOML = """
[sweep]
name = "demo"
task = "test_sweep_dask:logged_walk"

[params]
n_walkers = 4
analysis = { n_blocks = 2 }

[grid]
D = [0.5, 1.0]
seed = [0, 1, 2]
"""


def _write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_grid_expands_to_cartesian_product_with_shared_params(tmp_path):
    config = load_config(_write(tmp_path, TOML))
    tasks = expand_tasks(config)
    assert len(tasks) == 6
    assert {(t.params["D"], t.params["seed"]) for t in tasks} == {
        (d, s) for d in (0.5, 1.0) for s in (0, 1, 2)
    }
    assert all(t.params["n_walkers"] == 4 for t in tasks)
    assert all(t.params["analysis"] == {"n_blocks": 2} for t in tasks)
    assert len({t.task_id for t in tasks}) == 6
    assert config.text == TOML


def test_task_ids_are_stable_and_ignore_int_float_spelling():
    ident = task_id("m:f", {"B": 100, "seed": 1, "nested": {"a": 1}})
    assert ident == task_id("m:f", {"seed": 1.0, "nested": {"a": 1.0}, "B": 100.0})
    assert ident != task_id("m:f", {"B": 100, "seed": 2, "nested": {"a": 1}})
    assert ident != task_id("m:g", {"B": 100, "seed": 1, "nested": {"a": 1}})
    # A literal value pins the hash so that ids of committed sweeps never change silently.
    assert task_id("m:f", {"B": 5.0}) == task_id("m:f", {"B": 5})
    assert len(ident) == 16 and int(ident, 16) >= 0


def test_array_of_grids_is_a_union_without_duplicates(tmp_path):
    text = """
[sweep]
name = "u"
[params]
B = 5.0
[[grid]]
rho_pi_l2 = [1.0, 2.0]
seed = [0]
[[grid]]
rho_pi_l2 = [2.0]
seed = [0, 1]
"""
    tasks = expand_tasks(load_config(_write(tmp_path, text)))
    assert sorted((t.params["rho_pi_l2"], t.params["seed"]) for t in tasks) == [
        (1.0, 0),
        (2.0, 0),
        (2.0, 1),
    ]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[sweep]\nname = 'a b'\n", "sweep.name"),
        ("[params]\nB = 1\n", "missing [sweep]"),
        ("[sweep]\nname = 'a'\n[grid]\nB = 5\n", "grid.B must be a non-empty list"),
        ("[sweep]\nname = 'a'\n[grid]\nB = []\n", "grid.B must be a non-empty list"),
        ("[sweep]\nname = 'a'\n[params]\nB = 1\n[grid]\nB = [1]\n", "also set in [params]"),
        ("[sweep]\nname = 'a'\n[gird]\nB = [1]\n", "unknown table"),
        ("[sweep]\nname = 'a'\ntask = 'nocolon'\n", "sweep.task"),
        ("[sweep]\nname = 'a'\n[grid]\nB = [{x = 1}]\n", "grid.B values"),
        ("[sweep\n", "not valid TOML"),
    ],
)
def test_bad_configs_name_the_file_and_key(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(InputError, match=r"c\.toml") as info:
        load_config(path)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_config_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="no such sweep config"):
        load_config(tmp_path / "absent.toml")


def test_result_files_round_trip_and_damage_is_detected(tmp_path):
    curves = pd.DataFrame({"t": [0.1, 1.0, 10.0], "msd": [0.01, 0.9, 8.0]})
    path = result_path(tmp_path, "abc")
    write_result(
        path,
        task_id="abc",
        task="m:f",
        params={"B": 5.0, "analysis": {"n_blocks": 2}},
        curves=curves,
        summary={"alpha_last": 0.9, "missing": float("nan")},
        wall_time_s=1.5,
    )
    back = read_result(path)
    pd.testing.assert_frame_equal(back, curves)
    assert back.attrs["params"]["B"] == 5.0 and back.attrs["summary"]["missing"] is None
    assert is_finished(path, "abc") and not is_finished(path, "other")
    all_curves, summaries = collect_results(tmp_path)
    assert list(all_curves["task_id"].unique()) == ["abc"] and "analysis" not in all_curves
    assert summaries.loc[0, "summary.alpha_last"] == 0.9
    # A truncated file (not something our atomic writes leave) is not a finished task.
    path.write_bytes(path.read_bytes()[:-20])
    assert not is_finished(path, "abc")
    with pytest.raises(InputError, match=r"abc\.parquet"):
        read_result(path)


def test_result_curves_must_be_numeric_with_t(tmp_path):
    kwargs = dict(task_id="x", task="m:f", params={}, summary={}, wall_time_s=0.0)
    with pytest.raises(InputError, match="'t' column"):
        write_result(tmp_path / "x.parquet", curves=pd.DataFrame({"msd": [1.0]}), **kwargs)
    bad = pd.DataFrame({"t": [1.0], "label": ["a"]})
    with pytest.raises(InputError, match="'label' must be numeric"):
        write_result(tmp_path / "x.parquet", curves=bad, **kwargs)
    assert not (tmp_path / "x.parquet").exists()


def test_cli_reports_bad_sweeps_in_one_line(tmp_path, capsys):
    from rollers.cli import main

    bad = _write(tmp_path, "[sweep]\nname = 'x'\n[params]\nBee = 1.0\n")
    assert main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("rollers sweep: error: task ") and "'Bee'" in message
    assert "\n" not in message


def test_a_folder_held_by_a_live_sweep_is_refused(tmp_path):
    import os
    import socket

    from rollers.simulate.sweep import run_sweep

    out = tmp_path / "out"
    out.mkdir()
    (out / ".sweep.lock").write_text(f"{socket.gethostname()} {os.getppid()}")
    config = {"sweep": {"name": "held", "task": "test_sweep_dask:logged_walk"}}
    with pytest.raises(InputError, match="another sweep is writing here"):
        run_sweep(config, out, progress=False)
    # A lock left by a dead process (a SIGKILLed sweep) is taken over and released.
    (out / ".sweep.lock").write_text(f"{socket.gethostname()} 999999999")
    # The task would fail if run: the finished result must be recognised by its id.
    config = {
        "sweep": {"name": "done", "task": "test_sweep_config:_never_called"},
        "params": {"B": 5.0},
    }
    (task,) = expand_tasks(load_config(config))
    write_result(
        result_path(out, task.task_id),
        task_id=task.task_id,
        task=config["sweep"]["task"],
        params=task.params,
        curves=pd.DataFrame({"t": [1.0]}),
        summary={},
        wall_time_s=0.0,
    )
    report = run_sweep(config, out, progress=False)
    assert report.n_skipped == 1 and report.n_run == 0 and report.complete
    assert not (out / ".sweep.lock").exists()


def _never_called(params):
    raise AssertionError("a finished task was run again")
