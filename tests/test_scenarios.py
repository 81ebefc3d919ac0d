"""Every shipped scenario validates and smoke-runs (shortened) at its seed."""

from __future__ import annotations

from pathlib import Path

import pytest

import swarmkit
from swarmkit import ScenarioError
from swarmkit.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def test_there_are_scenarios():
    names = {p.stem for p in SCENARIOS}
    assert {"quickstart", "selection-pressure"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_validates_and_smoke_runs(path, tmp_path):
    sc = load_scenario(path)
    for key, values in sc.sweep.items():  # every sweep value is a valid scenario
        for value in values:
            load_scenario(path, {key: value})
    steps = min(300, sc.meta.steps // 8)  # 30 generations of faea-regression
    if sc.sweep:  # a single run of an experiment needs every axis fixed
        with pytest.raises(ScenarioError, match="run_experiment"):
            swarmkit.run(path, out=tmp_path, steps=steps)
    first = {key: values[0] for key, values in sc.sweep.items()}
    run = swarmkit.load(swarmkit.run(path, out=tmp_path, steps=steps, overrides=first))
    assert run.status == "complete" and run.attrs["steps_done"] == steps


def test_faea_regression_has_the_thesis_parameters():
    sc = load_scenario(ROOT / "scenarios" / "faea-regression.toml")
    s = sc.setup
    assert s.robot.params.count == 80 and sc.meta.steps == 240
    assert (s.controller.params.add_nodes, s.controller.params.add_connections) == (
        15,
        30,
    )
    ev = s.evolution.params
    assert ev.history_probability == 0.5 and ev.selection.type == "roulette"
    assert ev.variation.params.sigma == 0.2 and ev.variation.params.boundary == "none"
    assert sc.sweep["evolution.history_probability"] == (0.5, 0.0)
    (entry,) = sc.schedule
    assert (entry.every, entry.unit) == (30, "generations")
    assert entry.changes[0].values == (2, 1)


def test_selection_pressure_is_thesis_scale():
    sc = load_scenario(ROOT / "scenarios" / "selection-pressure.toml")
    s = sc.setup
    assert s.robot.params.count == 50 and s.world.params.items.count == 150
    assert sc.meta.steps == 500_000
    ev = s.evolution.params
    assert (ev.evaluation_steps, ev.evaluation_jitter, ev.listening_steps) == (
        2000,
        500,
        200,
    )
    assert ev.variation.params.sigma == 0.5
    assert sc.sweep["evolution.selection.pressure"] == (0.0, 0.25, 0.5, 0.75, 1.0)
    assert [x.type for x in s.sensors] == ["obstacle-rays", "item-rays"]
    assert s.robot.params.rays == 8


def test_quickstart_is_a_real_run_in_seconds(tmp_path):
    run = swarmkit.load(
        swarmkit.run(ROOT / "scenarios" / "quickstart.toml", out=tmp_path)
    )
    assert run.status == "complete" and run.generations >= 20
    assert run.summary["items collected"] > 0


def test_an_experiment_over_component_types_plans_valid_runs():
    from swarmkit.experiment import plan

    sc = load_scenario(ROOT / "scenarios" / "odneat-navigation.toml")
    runs = plan(sc, replicates=1)
    types = [r.scenario["evolution"]["marker"]["type"] for r in runs]
    assert types == ["gene-clocks", "timestamps", "drifting-timestamps"]
    for r in runs:  # the resolved gene-clocks parameters do not leak across
        load_scenario(r.scenario, registry=sc.registry)
