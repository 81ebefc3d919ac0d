"""Progress of experiments: per-run reports from every executor, an ETA that
leaves out compiling, and the live display drawn with rich."""

from __future__ import annotations

import io
import math
import subprocess
import sys
import textwrap
import time

import pytest
from conftest import default_signals

import swarmkit
from swarmkit import testing
from swarmkit.display import ExperimentDisplay, RunBar
from swarmkit.progress import SMOOTHING_S, ExperimentProgress, eta_text

AXIS = "evolution.selection.pressure"


def four_runs(workers=2) -> ExperimentProgress:
    steps = {f"r{i}.h5": 1000 for i in range(4)}
    return ExperimentProgress(total=4, done=0, steps=steps, workers=workers)


def test_the_eta_is_unknown_while_the_runs_compile_then_counts_the_steps_left():
    p = four_runs()
    p.started("r0.h5")
    p.started("r1.h5")
    p.advanced("r0.h5", 0, 1000, 0.0, now=1.0)  # compiling: no rate yet
    assert math.isnan(p.eta_s())
    p.advanced("r0.h5", 100, 1000, 100.0, now=2.0)
    p.advanced("r1.h5", 100, 1000, 100.0, now=2.0)
    # 900 + 900 running, 2 x 1000 waiting, at 100 steps/s on each of 2 workers
    assert p.eta_s() == pytest.approx(3800 / 200)
    snap = p.snapshot()
    assert snap["running"] == 2 and snap["total"] == 4
    assert {r["file"]: r["step"] for r in snap["runs"]} == {"r0.h5": 100, "r1.h5": 100}


def test_the_last_run_alone_is_not_shared_between_idle_workers():
    p = four_runs()
    for f in ("r0.h5", "r1.h5", "r2.h5"):
        p.started(f)
        p.finished(f, "complete", 5.0)
    p.started("r3.h5")
    p.advanced("r3.h5", 500, 1000, 50.0, now=1.0)
    # one run left: the second worker cannot help, so 500 / 50, not 500 / 100
    assert p.eta_s() == pytest.approx(10.0)
    assert p.snapshot()["done"] == 3


def test_a_passing_change_of_rate_moves_the_eta_only_a_little():
    p = four_runs(workers=1)
    p.started("r0.h5")
    p.advanced("r0.h5", 100, 1000, 100.0, now=0.0)
    p.advanced("r0.h5", 200, 1000, 400.0, now=1.0)  # one fast report
    keep = math.exp(-1.0 / SMOOTHING_S)
    per_worker = keep * 100 + (1 - keep) * 400
    expected = max((800 + 3000) / per_worker, 800 / 400.0)
    assert p.eta_s() == pytest.approx(expected)
    assert p.eta_s() > 3800 / 400 * 2  # far from the instantaneous 9.5 s


def test_without_reports_the_eta_uses_wall_times_of_steady_runs():
    p = four_runs(workers=2)
    p.finished("r0.h5", "complete", 30.0)  # each worker's first run compiled
    p.finished("r1.h5", "complete", 30.0)
    assert p.eta_s() == pytest.approx(30.0 * 2 / 2)  # nothing steady yet
    p.finished("r2.h5", "failed", 4.0)
    assert p.eta_s() == pytest.approx(4.0 * 1 / 2)
    assert p.snapshot()["failed"] == 1
    p.finished("r3.h5", "complete", 4.0)
    assert p.eta_s() == 0.0


def test_eta_text():
    assert eta_text(75.9) == "1:15"
    assert eta_text(3 * 3600 + 62) == "3:01:02"
    assert eta_text(math.nan) == "?"


@pytest.mark.parametrize(("executor", "jobs"), [("local", 1), ("local", 2)])
def test_local_executors_report_each_runs_steps(tmp_path, executor, jobs):
    data = testing.small_scenario(scenario__steps=400, scenario__sample_every=50)
    data["sweep"] = {AXIS: [0.0, 1.0]}
    snaps = []
    swarmkit.run_experiment(
        data,
        out=tmp_path,
        replicates=1,
        jobs=jobs,
        executor=executor,
        progress=snaps.append,
    )
    seen: dict[str, set] = {}
    for snap in snaps:
        assert snap["total"] == 2
        assert snap["running"] == len(snap["runs"]) <= jobs
        for r in snap["runs"]:
            seen.setdefault(r["file"], set()).add(r["step"])
            assert r["steps"] == 400
    assert sorted(seen) == ["pressure=0.0/rep-000.h5", "pressure=1.0/rep-000.h5"]
    assert all({0, 400} <= steps for steps in seen.values())  # first and last
    assert snaps[-1]["done"] == 2 and snaps[-1]["runs"] == []
    assert snaps[-1]["eta_s"] == 0.0


def test_dask_workers_send_each_runs_progress_as_events(tmp_path):
    """Dask delivers worker events asynchronously (a report may come after
    the run's outcome, and is then dropped), so the path itself is checked:
    a task's reports reach a client subscribed to its topic."""
    distributed = pytest.importorskip("distributed")
    from swarmkit.executors.cluster import run_reporting_task
    from swarmkit.scenario import load_scenario

    data = testing.small_scenario(scenario__steps=300, scenario__sample_every=50)
    task = {
        "scenario": load_scenario(data).to_dict(),
        "path": str(tmp_path / "run.h5"),
        "progress_topic": "swarmkit-progress-test",
    }
    events = []
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True,
            host="127.0.0.1", dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):  # fmt: skip
        client.subscribe_topic("swarmkit-progress-test", events.append)
        outcome = client.submit(run_reporting_task, task, pure=False).result()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not any(
            e[1]["at"][0] == 300 for e in events
        ):
            time.sleep(0.1)
    assert outcome["status"] == "complete"
    steps = [e[1]["at"][0] for e in events]
    assert steps[0] == 0 and steps[-1] == 300
    assert all(e[1]["path"] == task["path"] for e in events)


def test_an_experiment_on_dask_ends_with_every_run_done(tmp_path):
    pytest.importorskip("distributed")
    data = testing.small_scenario(scenario__steps=300)
    data["sweep"] = {AXIS: [0.0, 1.0]}
    snaps = []
    swarmkit.run_experiment(
        data, out=tmp_path, replicates=1, executor="dask", jobs=1,
        progress=snaps.append,
    )  # fmt: skip
    files = {"pressure=0.0/rep-000.h5", "pressure=1.0/rep-000.h5"}
    assert all({r["file"] for r in s["runs"]} <= files for s in snaps)
    assert snaps[-1]["done"] == 2 and snaps[-1]["runs"] == []


def snapshot(done=1, runs=()):
    return {
        "done": done,
        "failed": 0,
        "running": len(runs),
        "total": 4,
        "eta_s": 83.0,
        "runs": list(runs),
    }


RUN = {"file": "pressure=0.5/rep-001.h5", "step": 1200, "steps": 5000}


def test_the_live_display_draws_an_overall_bar_and_a_line_per_running_run():
    out = io.StringIO()
    display = ExperimentDisplay(stream=out, live=True)
    display(snapshot(runs=[{**RUN, "steps_per_s": 12345.0}]))
    display(snapshot(runs=[{**RUN, "step": 1300, "steps_per_s": 12345.0}]))
    display.close()
    text = out.getvalue()
    assert "1/4 done, 1 running, 0 failed, ETA 1:23" in text
    assert "pressure=0.5/rep-001.h5" in text
    assert "1,300/5,000 steps  12,345 steps/s" in text
    display = ExperimentDisplay(stream=io.StringIO(), live=True)
    display(snapshot(runs=[{**RUN, "step": 0, "steps_per_s": 0.0}]))
    display.close()
    assert "starting (compiling kernels)" in display.console.file.getvalue()


def test_the_plain_display_prints_a_line_when_a_run_ends():
    out = io.StringIO()
    display = ExperimentDisplay(stream=out, live=False)
    display(snapshot(done=0, runs=[{**RUN, "steps_per_s": 10.0}]))
    display(snapshot(done=0, runs=[{**RUN, "step": 1300, "steps_per_s": 10.0}]))
    display(snapshot(done=1))
    display.close()
    assert out.getvalue().splitlines() == [
        "runs 0/4 done, 1 running, 0 failed, ETA 1:23",
        "runs 1/4 done, 0 running, 0 failed, ETA 1:23",
    ]


def test_the_run_bar_on_a_terminal_shows_steps_rate_and_eta():
    out = io.StringIO()
    bar = RunBar("quickstart", 2000, stream=out, live=True)
    bar.update(100, now=10.0)
    bar.update(1100, now=11.0)  # 1000 steps/s since the first sample
    bar.close()
    assert "quickstart" in out.getvalue()
    assert "1,100/2,000 steps  1,000 steps/s  ETA 0:00" in out.getvalue()


def test_a_script_without_a_main_guard_runs_an_experiment_in_a_pool(tmp_path):
    """Spawned workers import the parent's main script unless told not to: a
    script without `if __name__ == "__main__":` would start again in each."""
    script = tmp_path / "sweep.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import swarmkit
            from swarmkit import testing

            data = testing.small_scenario(scenario__steps=200)
            data["sweep"] = {{"{AXIS}": [0.0, 1.0]}}
            exp = swarmkit.run_experiment(data, out="out", replicates=1, jobs=2)
            print("runs", len(exp.runs))
            """
        )
    )
    done = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=default_signals,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "runs 2"


def test_a_report_arriving_after_the_run_ended_does_not_bring_it_back():
    p = four_runs()
    p.started("r0.h5")
    p.finished("r0.h5", "complete", 3.0)
    p.advanced("r0.h5", 1000, 1000, 50.0, now=1.0)  # Dask's events may be late
    assert p.snapshot()["runs"] == [] and p.snapshot()["done"] == 1
