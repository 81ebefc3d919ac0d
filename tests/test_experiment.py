"""Experiments: the grid, seeds by position, skipping finished runs,
executors (in-process, process pool, a real Dask LocalCluster), report."""

from __future__ import annotations

import re
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomli_w
from click.testing import CliRunner
from conftest import default_signals

import swarmkit
from swarmkit import OutputError, ScenarioError, testing
from swarmkit.cli import main
from swarmkit.executors import ExecutorError
from swarmkit.experiment import plan, read_index, run_experiment
from swarmkit.report import write_report
from swarmkit.scenario import load_scenario

AXIS = "evolution.selection.pressure"


def scenario(**changes):
    data = testing.small_scenario(**{"scenario__steps": 300, **changes})
    data["sweep"] = {AXIS: [0.0, 0.5, 1.0]}
    return data


def same(a, b) -> bool:
    """Equal arrays, NaN equal to NaN (the founders' parent fitness)."""
    a, b = np.asarray(a), np.asarray(b)
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def datasets(path) -> dict:
    out = {}
    with h5py.File(path) as f:
        f.visititems(
            lambda n, o: (
                out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None
            )
        )
    return out


def test_plan_is_the_grid_with_seeds_from_positions():
    sc = load_scenario(scenario())
    runs = plan(sc, replicates=2)
    assert [(r.condition, r.replicate) for r in runs] == [
        ("pressure=0.0", 0),
        ("pressure=0.0", 1),
        ("pressure=0.5", 0),
        ("pressure=0.5", 1),
        ("pressure=1.0", 0),
        ("pressure=1.0", 1),
    ]
    assert len({r.seed for r in runs}) == 6
    assert runs[2].scenario["evolution"]["selection"]["pressure"] == 0.5
    assert runs[2].scenario["scenario"]["seed"] == runs[2].seed
    assert "sweep" not in runs[2].scenario
    # narrowing keeps every run's seed: it is a subset of the same grid
    narrowed = plan(sc, axes={AXIS: [0.5]}, replicates=2)
    assert [(r.file, r.seed) for r in narrowed] == [(r.file, r.seed) for r in runs[2:4]]
    fixed = plan(load_scenario(scenario(), {AXIS: 1.0}), fixed=[AXIS], replicates=1)
    assert [r.file for r in fixed] == ["pressure=1.0/rep-000.h5"]
    with pytest.raises(ScenarioError, match="not one of the sweep values"):
        plan(sc, axes={AXIS: [0.3]})


def test_local_executors_give_identical_files_and_rerun_skips(tmp_path):
    sc = load_scenario(scenario())
    a = run_experiment(sc, out=tmp_path / "a", replicates=2, jobs=1)
    b = run_experiment(sc, out=tmp_path / "b", replicates=2, jobs=2)
    assert (a.complete, b.complete, a.failed) == (6, 6, 0)
    for row in read_index(tmp_path / "a"):
        assert row["status"] == "complete"
        da, db = (
            datasets(tmp_path / "a" / row["file"]),
            datasets(tmp_path / "b" / row["file"]),
        )
        assert da.keys() == db.keys()
        assert all(same(da[k], db[k]) for k in da)
    again = run_experiment(sc, out=tmp_path / "a", replicates=2, jobs=1)
    assert (again.skipped, again.complete) == (6, 6)
    # an interrupted run and a corrupt file are redone; the rest are kept
    with h5py.File(tmp_path / "a" / "pressure=0.5/rep-001.h5", "a") as f:
        f.attrs["status"] = "interrupted"
    (tmp_path / "a" / "pressure=1.0/rep-000.h5").write_bytes(b"garbage")
    redo = run_experiment(sc, out=tmp_path / "a", replicates=3, jobs=1)
    assert (redo.total, redo.skipped, redo.complete) == (9, 4, 9)


def test_folder_of_another_experiment_is_refused(tmp_path):
    run_experiment(load_scenario(scenario()), out=tmp_path, replicates=1)
    other = load_scenario(scenario(robot__count=5))
    with pytest.raises(OutputError, match=r"robot.count is 8 there, 5 here"):
        run_experiment(other, out=tmp_path, replicates=1)
    # narrowing or more replicates is the same experiment
    run_experiment(
        load_scenario(scenario()), out=tmp_path, replicates=2, axes={AXIS: [1.0]}
    )


def test_a_failing_run_is_recorded_and_the_rest_go_on(tmp_path):
    data = scenario()
    data["scenario"]["plugins"] = ["failing_plugin"]
    data["task"] = {"type": "failing-task", "at_step": 10**6}
    data["sweep"] = {"task.at_step": [50, 10**6]}
    result = run_experiment(load_scenario(data), out=tmp_path, replicates=2, jobs=2)
    assert (result.complete, result.failed) == (2, 2)
    rows = {r["file"]: r for r in read_index(tmp_path)}
    failed = [r for r in rows.values() if r["status"] == "failed"]
    assert {r["condition"] for r in failed} == {"at_step=50"}
    assert all("the sensor fell off" in r["error"] for r in failed)
    assert swarmkit.load(tmp_path / failed[0]["file"]).status == "failed"


def test_dask_local_cluster_matches_the_local_executor(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    sc = load_scenario(scenario())
    run_experiment(sc, out=tmp_path / "local", replicates=1, jobs=1)
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        result = run_experiment(
            sc,
            out=tmp_path / "dask",
            replicates=1,
            executor="dask",
            scheduler=cluster.scheduler_address,
        )
    assert result.complete == 3
    for row in read_index(tmp_path / "local"):
        a = datasets(tmp_path / "local" / row["file"])
        b = datasets(tmp_path / "dask" / row["file"])
        assert all(same(a[k], b[k]) for k in a), row["file"]


def test_dask_without_an_address_starts_a_local_cluster(tmp_path):
    pytest.importorskip("distributed")
    sc = load_scenario(scenario())
    result = run_experiment(
        sc, out=tmp_path, replicates=1, axes={AXIS: [1.0]}, executor="dask", jobs=1
    )
    assert result.complete == 1


def test_a_scheduler_that_does_not_answer_fails_fast(tmp_path):
    pytest.importorskip("distributed")
    start = time.monotonic()
    with pytest.raises(
        ExecutorError, match="no Dask scheduler answered at tcp://127.0.0.1:9"
    ):
        run_experiment(
            load_scenario(scenario()),
            out=tmp_path,
            replicates=1,
            executor="dask",
            scheduler="tcp://127.0.0.1:9",
        )
    assert time.monotonic() - start < 20
    assert not tmp_path.joinpath("experiment.toml").exists()  # nothing half-made


def test_unwritable_experiment_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="cannot be written"):
        run_experiment(load_scenario(scenario()), out=blocker / "e", replicates=1)


def test_report_tables_csv_figures_and_skipped_files(tmp_path):
    sc = load_scenario(scenario())
    run_experiment(sc, out=tmp_path, replicates=3, jobs=1)
    (tmp_path / "pressure=0.5" / "rep-002.h5").write_bytes(b"not hdf5")
    exp = swarmkit.load_experiment(tmp_path)
    assert exp.conditions == ["pressure=0.0", "pressure=0.5", "pressure=1.0"]
    assert [len(exp.runs[c]) for c in exp.conditions] == [3, 2, 3]
    assert exp.skipped[0][0] == "pressure=0.5/rep-002.h5"
    lengths = [n for ns in exp.lengths.values() for n in ns]
    assert exp.generations == min(lengths) and exp.truncated == (
        max(lengths) > min(lengths)
    )
    assert exp.swarm_fitness("pressure=1.0").shape == (3, exp.generations)
    per, target = exp.measures(budget=0.9, target_frac=0.75)
    top = max(exp.swarm_fitness(c).max() for c in exp.conditions)
    assert target == pytest.approx(0.75 * top)
    text, out = write_report(tmp_path)
    assert "skipped pressure=0.5/rep-002.h5" in text
    assert "Mann-Whitney U, two-sided" in text and "f_c" in text
    rows = (out / "measures.csv").read_text().splitlines()
    assert len(rows) == 1 + 8 and rows[0].startswith("condition,file,seed,")
    # the four online measures and the strategy's two (the local-list size)
    assert len((out / "mann_whitney.csv").read_text().splitlines()) == 1 + 6 * 3
    assert "list_size_at_selection" in text and "selections_two_or_more" in text
    pytest.importorskip("matplotlib")
    for name in ("swarm_fitness", "measures", "list_sizes"):  # the last: medea's
        for ext in ("png", "pdf"):
            assert (out / f"{name}.{ext}").stat().st_size > 1000


def test_cli_experiment_and_report(tmp_path):
    path = tmp_path / "exp.toml"
    path.write_text(tomli_w.dumps(scenario()))
    runner = CliRunner()
    args = ["run", str(path), "--replicates", "2", "--out", str(tmp_path / "e"),
            "--axis", f"{AXIS}=0.0,1.0"]  # fmt: skip
    res = runner.invoke(main, args)
    assert res.exit_code == 0, res.output
    assert "4 runs, 4 complete" in res.output and "runs 4/4 done" in res.output
    # the main measure per condition, from the files just written
    from swarmkit import metrics

    exp = swarmkit.load_experiment(tmp_path / "e")
    measures, _ = exp.measures()
    for label in ("pressure=0.0", "pressure=1.0"):
        med = metrics.quartiles(measures[label]["f_c"])[1]
        row = next(ln for ln in res.output.splitlines() if ln.strip().startswith(label))
        assert row.split()[1:3] == ["2", f"{med:.4g}"]
    res = runner.invoke(main, args)  # the same command again
    assert "0 completed now, 4 skipped (already complete)" in res.output
    res = runner.invoke(main, ["report", str(tmp_path / "e"), "--no-plots", "--full"])
    assert res.exit_code == 0 and "pressure=0.0 vs pressure=1.0" in res.output
    assert "Holm correction" in res.output and "A12 = " in res.output
    header = (tmp_path / "e" / "report" / "mann_whitney.csv").read_text().split("\n")[0]
    assert header.split(",")[4:9] == ["p", "p_adjusted", "correction", "A12", "effect"]
    short = runner.invoke(main, ["report", str(tmp_path / "e"), "--no-plots"]).output
    listed = [ln for ln in short.splitlines() if " vs " in ln]
    # one pair, six measures: the four online ones and the strategy's two
    n_sig = int(re.search(r"(\d+) of 6 comparisons significant", short).group(1))
    assert len(listed) == n_sig and all(ln.rstrip().endswith("*") for ln in listed)
    res = runner.invoke(main, ["report", str(tmp_path)])
    assert res.exit_code == 1 and "not an experiment folder" in res.output
    res = runner.invoke(
        main,
        [
            "run",
            str(path),
            "--executor",
            "dask",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--out",
            str(tmp_path / "d"),
        ],
    )
    assert res.exit_code == 1 and "no Dask scheduler answered" in res.output
    assert "Traceback" not in res.output


def test_single_run_when_every_axis_is_fixed(tmp_path):
    path = tmp_path / "exp.toml"
    path.write_text(tomli_w.dumps(scenario()))
    res = CliRunner().invoke(
        main,
        [
            "run",
            str(path),
            "--quiet",
            "--seed",
            "3",
            "--out",
            str(tmp_path),
            "--set",
            f"{AXIS}=0.5",
        ],
    )
    assert res.exit_code == 0, res.output
    assert Path(tmp_path / "small-seed3.h5").exists()
    # the README's order: the single run, then the experiment, same folder
    res = CliRunner().invoke(
        main, ["run", str(path), "--quiet", "--out", str(tmp_path), "--replicates", "2"]
    )
    assert res.exit_code == 0, res.output
    assert len(read_index(tmp_path)) == 6 and (tmp_path / "small-seed3.h5").exists()
    # --replicates 1 with every axis fixed is a single run again
    data = scenario()
    data["scenario"]["replicates"] = 3
    path.write_text(tomli_w.dumps(data))
    res = CliRunner().invoke(
        main, ["run", str(path), "--quiet", "--out", str(tmp_path / "one"),
               "--set", f"{AXIS}=0.5", "--replicates", "1"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert (tmp_path / "one" / "small-seed1.h5").exists()
    assert not (tmp_path / "one" / "index.csv").exists()


def test_a_folder_with_run_files_in_subfolders_is_refused(tmp_path):
    (tmp_path / "elsewhere").mkdir()
    swarmkit.run(testing.small_scenario(scenario__steps=50), out=tmp_path / "elsewhere")
    with pytest.raises(OutputError, match="not part of an experiment"):
        run_experiment(load_scenario(scenario()), out=tmp_path, replicates=1)


def test_ctrl_c_stops_an_experiment_and_keeps_what_finished(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    data = scenario(scenario__steps=5000)
    path = tmp_path / "exp.toml"
    path.write_text(tomli_w.dumps(data))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "swarmkit.cli",
            "run",
            str(path),
            "--replicates",
            "4",
            "--jobs",
            "2",
            "--out",
            str(tmp_path / "e"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=default_signals,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # wait until some runs are complete
        if sum(r["status"] == "complete" for r in read_index(tmp_path / "e")) >= 1:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    statuses = [r["status"] for r in read_index(tmp_path / "e")]
    assert "complete" in statuses and len(statuses) == 12
    again = run_experiment(load_scenario(data), out=tmp_path / "e", replicates=4)
    assert again.complete == 12 and again.skipped == statuses.count("complete")


def test_run_experiment_from_python_and_run_refusing_a_sweep(tmp_path):
    with pytest.raises(ScenarioError, match=r"sweep: open axes .*run_experiment"):
        swarmkit.run(scenario(), out=tmp_path / "single")
    assert not (tmp_path / "single").exists()
    exp = swarmkit.run_experiment(
        scenario(), out=tmp_path / "exp", replicates=2, axes={AXIS: [0.0, 1.0]},
        overrides={"robot.count": 6}, steps=200,
    )  # fmt: skip
    assert exp.conditions == ["pressure=0.0", "pressure=1.0"]
    runs = [r for rs in exp.runs.values() for r in rs]
    assert len(runs) == 4 and {r.n_robots for r in runs} == {6}
    assert {r.attrs["steps"] for r in runs} == {200}
    # the same call again keeps the complete runs
    again = swarmkit.run_experiment(
        scenario(), out=tmp_path / "exp", replicates=2, axes={AXIS: [0.0, 1.0]},
        overrides={"robot.count": 6}, steps=200,
    )  # fmt: skip
    assert [r.path for rs in again.runs.values() for r in rs] == [r.path for r in runs]
    # one axis fixed by an override: a single condition, still an experiment
    one = swarmkit.run_experiment(
        scenario(), out=tmp_path / "one", replicates=2, overrides={AXIS: 0.5}
    )
    assert len(one.conditions) == 1


def test_the_samples_figure_names_measures_by_meaning_and_unit(tmp_path):
    pytest.importorskip("matplotlib")
    from swarmkit import plots

    exp = swarmkit.run_experiment(scenario(), out=tmp_path / "e", replicates=2)
    fig = plots._samples_figure(exp)
    try:
        titles = {ax.get_title().split("\n")[0]: ax for ax in fig.axes}
        assert set(titles) == {  # no empty panel
            "active_robots", "items_collected",
            "selection_list_size", "selection_two_or_more",
        }  # fmt: skip
        items = titles["items_collected"]
        assert "items collected since the previous sample" in items.get_title()
        assert items.get_ylabel() == "items" and items.get_xlabel() == "step"
        assert items.get_legend() is None and len(fig.legends) == 1  # outside the data
        assert [t.get_text() for t in fig.legends[0].get_texts()] == exp.conditions
    finally:
        fig.savefig(tmp_path / "samples.png")
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_measure_and_fitness_figures_are_labelled_and_marked(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from swarmkit import plots

    rng = np.random.default_rng(1)
    per = {c: {k: rng.normal(mu, 1, 5) for k in ("f_c", "f_b", "g_f", "f_a")}
           for c, mu in (("low", 0.0), ("high", 10.0))}  # fmt: skip
    tests = [{"measure": "f_c", "a": "low", "b": "high", "significant": True,
              "p_adjusted": 0.004}]  # fmt: skip
    fig = plots._measures_figure(per, tests)
    try:
        f_c = fig.axes[0]
        assert f_c.get_ylabel() == "swarm fitness"
        assert [t.get_text() for t in f_c.texts] == ["**"]  # the significant pair
        assert not fig.axes[1].texts  # f_b: nothing significant
        assert "box plots" in fig._suptitle.get_text()  # 5 runs: no violins
        assert not any(
            c.__class__.__name__ == "PolyCollection" for c in f_c.collections
        )
    finally:
        plt.close(fig)
    data = scenario()
    data["scenario"]["description"] = "Selection pressure, three values"
    exp = swarmkit.run_experiment(data, out=tmp_path / "e", replicates=2)
    fig = plots._fitness_figure(exp, target=1.0, budget=0.9)
    try:
        ax = fig.axes[0]
        assert ax.get_title() == "Selection pressure, three values"
        assert ax.get_xlabel() == "generation" and "swarm fitness" in ax.get_ylabel()
        legend = ax.get_legend()
        assert legend.get_bbox_to_anchor().y0 < ax.bbox.y0  # below the axes
    finally:
        plt.close(fig)
