"""The command line as a user types it: commands, summaries, bad input."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
import tomli_w
from click.testing import CliRunner

import swarmkit
from swarmkit import testing
from swarmkit.cli import main

ROOT = Path(__file__).resolve().parent.parent


def cli(*args, ok=True):
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert "Traceback" not in result.output
    if ok:
        assert result.exit_code == 0, result.output
    else:
        assert result.exit_code != 0, result.output
        assert isinstance(result.exception, SystemExit), result.exception
    return result


def scenario_file(tmp_path, data=None, name="small.toml"):
    path = tmp_path / name
    path.write_text(tomli_w.dumps(data or testing.small_scenario()))
    return path


def test_run_prints_a_summary_and_writes_the_file(tmp_path):
    path = scenario_file(tmp_path)
    out = cli("run", path, "--out", tmp_path / "o", "--quiet").output
    for line in (
        "generations",
        "swarm fitness   first",
        "items collected",
        "genomes born",
        "wall time",
        "small-seed1.h5",
    ):
        assert line in out
    assert (tmp_path / "o" / "small-seed1.h5").exists()


def test_run_options_seed_steps_set(tmp_path):
    path = scenario_file(tmp_path)
    cli(
        "run",
        path,
        "--out",
        tmp_path,
        "--seed",
        9,
        "--steps",
        150,
        "--quiet",
        "--set",
        "evolution.selection.pressure=0.5",
        "--set",
        "robot.count=5",
    )
    run = swarmkit.load(tmp_path / "small-seed9.h5")
    assert run.attrs["steps_done"] == 150 and run.n_robots == 5
    assert run.scenario["evolution"]["selection"]["pressure"] == 0.5


def test_same_run_again_is_kept_a_different_one_is_refused(tmp_path):
    path = scenario_file(tmp_path)
    cli("run", path, "--out", tmp_path, "--quiet")
    again = cli("run", path, "--out", tmp_path, "--quiet").output
    assert "already holds this run" in again and "kept it" in again
    before = (tmp_path / "small-seed1.h5").read_bytes()
    refused = cli(
        "run", path, "--out", tmp_path, "--quiet", "--set", "robot.count=4", ok=False
    ).output
    assert "holds a different run" in refused and "--overwrite" in refused
    assert (tmp_path / "small-seed1.h5").read_bytes() == before  # nothing lost
    cli(
        "run",
        path,
        "--out",
        tmp_path,
        "--quiet",
        "--set",
        "robot.count=4",
        "--overwrite",
    )
    assert swarmkit.load(tmp_path / "small-seed1.h5").n_robots == 4


def test_unwritable_output_folder(tmp_path):
    path = scenario_file(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    out = cli("run", path, "--out", blocker / "sub", "--quiet", ok=False).output
    assert "output folder cannot be written" in out and "--out" in out


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("[scenario\nname='x'\n", "is not valid TOML"),
        ("[world]\ntype = 'rectangle-arena'\n", "Did you mean 'rectangular-arena'"),
        ("[robot]\ncont = 3\n", "robot.cont: is not a known key. Did you mean 'count'"),
        ("[robot]\ncount = -3\n", "robot.count: must be a number >= 1"),
        ("[robot]\ncount = 'x'\n", "robot.count: must be integer"),
    ],
)
def test_bad_scenarios_get_one_paragraph_and_exit_1(tmp_path, content, expected):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    for command in ("run", "validate"):
        out = cli(command, path, ok=False).output
        assert expected in out and str(path) in out
        assert out.count("\n") <= 2  # one paragraph
    assert not (tmp_path / "runs").exists()


def test_missing_scenario_file(tmp_path):
    out = cli("run", tmp_path / "nope.toml", ok=False).output
    assert "no such scenario file" in out


def test_bad_override(tmp_path):
    path = scenario_file(tmp_path)
    out = cli("run", path, "--set", "evolution.selection.pressure=2", ok=False).output
    assert "evolution.selection.pressure: must be a number in [0, 1]; got 2" in out


def test_validate_and_plugins():
    out = cli("validate", ROOT / "scenarios" / "selection-pressure.toml").output
    assert "valid" in out and "50 robots" in out and "sweep" in out
    listing = cli("plugins").output
    for kind in ("world (", "sensor (", "strategy (", "selection (", "variation ("):
        assert kind in listing
    assert "sensor (scenario table: [[sensors]])" in listing
    assert "strategy (scenario table: [evolution])" in listing
    # the scenario's table names select a kind too
    by_table = cli("plugins", "--kind", "evolution").output
    assert by_table == cli("plugins", "--kind", "strategy").output
    assert "two-phase-medea" in by_table and "tournament  [plugin" not in by_table
    assert "tournament  [plugin selection, swarmkit" in listing
    assert "pressure: number = 1.0" in listing and "sigma: number = 0.5" in listing
    assert "max_speed: number = 4.0 [px/step]" in listing
    assert cli("plugins", "--kind", "nope", ok=False).exit_code == 1


def test_info_prints_what_a_run_file_holds(tmp_path):
    path = swarmkit.run(testing.small_scenario(), out=tmp_path)
    out = cli("info", path).output
    for key in (
        "scenario",
        "status",
        "complete",
        "steps",
        "robots",
        "generations",
        "final swarm fitness",
        "swarmkit version",
    ):
        assert key in out


def test_info_on_foreign_truncated_missing_files(tmp_path):
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = 1
    assert "not a swarmkit run file" in cli("info", foreign, ok=False).output
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    assert "truncated" in cli("info", junk, ok=False).output
    assert "no such run file" in cli("info", tmp_path / "none.h5", ok=False).output


def _swarmkit(*args, **kwargs):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests")}
    return subprocess.Popen(
        [sys.executable, "-m", "swarmkit.cli", *map(str, args)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # as at a terminal, whatever the shell that started the tests ignores
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        **kwargs,
    )


def test_plugin_failure_from_the_command_line(tmp_path):
    data = testing.small_scenario()
    data["scenario"]["plugins"] = ["failing_plugin"]
    data["task"] = {"type": "failing-task", "at_step": 100}
    proc = _swarmkit("run", scenario_file(tmp_path, data), "--out", tmp_path, "--quiet")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "Traceback" not in err
    assert "failing-task" in err and "the sensor fell off" in err
    assert swarmkit.load(tmp_path / "small-seed1.h5").status == "failed"


def test_ctrl_c_closes_the_file_as_interrupted(tmp_path):
    data = testing.small_scenario(scenario__steps=10**7, scenario__sample_every=10)
    proc = _swarmkit("run", scenario_file(tmp_path, data), "--out", tmp_path)
    path = tmp_path / "small-seed1.h5"
    deadline = time.monotonic() + 90
    running = None
    while time.monotonic() < deadline:  # wait until the run is logging
        try:  # readable while the run writes it; a read that meets a flush
            # half-way fails cleanly (RunFileError) and is simply tried again
            running = swarmkit.load(path)
            if running.attrs["steps_done"] > 0:
                break
        except swarmkit.RunFileError:
            pass
        time.sleep(0.2)
    assert running is not None and running.status == "running"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert "interrupted" in err
    run = swarmkit.load(path)
    assert run.status == "interrupted"
    assert run.attrs["steps_done"] >= running.attrs["steps_done"]
    assert run.genomes_born >= 8


def test_an_arena_too_large_for_the_grid_is_refused_before_anything_is_built(
    tmp_path,
):
    quick = ROOT / "scenarios" / "quickstart.toml"
    size = ["--set", "world.width=2000000", "--set", "world.height=2000000"]
    res = cli("run", quick, "--steps", "1", "--quiet", "--out", tmp_path, *size,
              ok=False)  # fmt: skip
    assert "world 'rectangular-arena'" in res.output
    assert "62502 x 62502 grid cells of 32 px" in res.output
    assert "make it smaller" in res.output


def test_validate_refuses_assemblies_that_cannot_run():
    quick = ROOT / "scenarios" / "quickstart.toml"
    res = cli("validate", quick, "--set", "controller.type=neat-network", ok=False)
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert "controller.type: controller 'neat-network' makes NEAT genomes" in res.output
    assert "strategy 'two-phase-medea'" in res.output
    assert "recurrent-perceptron" in res.output  # what would fit
    res = cli("validate", quick, "--set", "evolution.type=odneat", ok=False)
    assert "strategy 'odneat' ([evolution]) needs NEAT genomes" in res.output
    # the same check at the start of a run: a message, not a traceback
    res = cli("run", quick, "--steps", "10", "--set", "controller.type=neat-network",
              ok=False)  # fmt: skip
    assert res.exit_code == 1 and "makes NEAT genomes" in res.output
    # a set-up that fails: the table and the component's own message
    res = cli("validate", quick, "--set", "task.colour_rewards=[1.0, 2.0]", ok=False)
    assert res.exit_code == 1 and "task: the components cannot be set up" in res.output
    assert "colour_rewards has 2 values but the world has 1" in res.output
    # an installed plugin's module named in scenario.plugins is simply loaded once
    named = cli("validate", quick, "--set",
                'scenario.plugins=["swarmkit_plugins.foraging"]')  # fmt: skip
    assert "valid" in named.output
