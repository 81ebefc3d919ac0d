"""The example plugin's own tests: swarmkit's conformance kit, as a plugin
author would use it (see the plugin guide, "Test it with the conformance
kit")."""

from __future__ import annotations

import swarmkit_example_plugin as example
from swarmkit import testing


def test_the_rank_selection_conforms():
    testing.check_selection("rank", {"pressure": 2.0}, plugins=[example])


def test_the_light_sensor_conforms():
    testing.check_sensor("light", {"x": 100, "y": 100}, plugins=[example])


def test_the_light_sensor_joins_the_fused_pass():
    scenario = testing.small_scenario()
    scenario["sensors"].append({"type": "light", "x": 100, "y": 100})
    light = f"sensors[{len(scenario['sensors']) - 1}]"
    passes = testing.fused_passes(scenario, registry=testing.registry(example))
    assert any(light in roles for roles in passes), passes


def test_a_small_run_with_both(tmp_path):
    scenario = testing.small_scenario()
    scenario["evolution"]["selection"] = {"type": "rank"}
    scenario["sensors"].append({"type": "light", "x": 100, "y": 100})
    run = testing.run_small(
        scenario, tmp_path / "run.h5", registry=testing.registry(example)
    )
    assert run.status == "complete"
