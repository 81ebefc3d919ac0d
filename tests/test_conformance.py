"""Every built-in component passes the conformance kit a plugin author uses
(`swarmkit.testing.check_<kind>`), in a shipped scenario that uses it (cut
to a dozen robots) or else the small scenario; and the kit fails a
component that breaks its contract."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import broken_components as broken
import pytest

from swarmkit import testing
from swarmkit.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
REGISTRY = testing.registry()
CHECKS = {
    "sensor": testing.check_sensor,
    "actuator": testing.check_actuator,
    "controller": testing.check_controller,
    "selection": testing.check_selection,
    "variation": testing.check_variation,
    "task": testing.check_task,
    "strategy": testing.check_strategy,
    "observer": testing.check_observer,
    "world": testing.check_world,
    "marker": testing.check_marker,
    "aggregate": testing.check_aggregate,
    "communication": testing.check_communication,
    "body": testing.check_body,
}


def _types(data: dict) -> set[tuple[str, str]]:
    """(kind, type) of every component a resolved scenario uses."""
    ev = data.get("evolution", {})
    found = {
        ("world", data["world"]["type"]),
        ("controller", data["controller"]["type"]),
        ("task", data["task"]["type"]),
        ("communication", data["communication"]["type"]),
        ("strategy", ev["type"]),
        ("body", data["robot"]["type"]),
    }
    found |= {("sensor", s["type"]) for s in data.get("sensors", [])}
    found |= {("actuator", a["type"]) for a in data.get("actuators", [])}
    found |= {("observer", o["type"]) for o in data.get("observers", [])}
    for kind in ("selection", "variation", "marker", "aggregate"):
        if isinstance(ev.get(kind), dict):
            found.add((kind, ev[kind]["type"]))
    return found


#: shipped scenarios to take a base from, cheapest first (a faea-regression
#: step is a generation of 80 network evaluations)
CHEAPEST_FIRST = [
    "quickstart", "selection-pressure", "collaborative-foraging",
    "odneat-navigation", "odneat-collection", "faea-swarm-cyclic",
    "selection-pressure-512", "selection-pressure-listen-and-evaluate",
    "faea-regression",
]  # fmt: skip
STEPS_IN = {"faea-regression": 16}


def _shipped() -> list[tuple[str, dict]]:
    """Every shipped scenario, once per sweep value, resolved, cut down."""
    paths = sorted((ROOT / "scenarios").glob("*.toml"))
    order = {name: i for i, name in enumerate(CHEAPEST_FIRST)}
    out = []
    for path in sorted(paths, key=lambda p: order.get(p.stem, len(order))):
        sc = load_scenario(path)
        values = [{}] + [{k: v} for k, vs in sc.sweep.items() for v in vs]
        for fixed in values:
            data = load_scenario(path, fixed).to_dict()
            data.pop("sweep", None)
            data["robot"]["count"] = min(data["robot"]["count"], 12)
            out.append((path.stem, data))
    return out


SHIPPED = _shipped()


def _fits_the_small_scenario(kind: str, name: str) -> bool:
    from swarmkit.testing.conformance import _assembly

    data = _assembly(kind, name, None, None, 40)
    try:
        testing.build_run(data, REGISTRY)
    except Exception:  # noqa: BLE001 - it needs another assembly
        return False
    return True


def base_for(kind: str, name: str) -> tuple[dict | None, int]:
    """(scenario, steps) for the check: the small scenario where the
    component fits in it, else the cheapest shipped scenario using it."""
    if _fits_the_small_scenario(kind, name):
        return None, testing.conformance.STEPS
    for stem, data in SHIPPED:
        if (kind, name) in _types(data):
            return copy.deepcopy(data), STEPS_IN.get(stem, testing.conformance.STEPS)
    return None, testing.conformance.STEPS


BUILT_INS = [(kind, name) for kind, name, _ in REGISTRY.items() if kind in CHECKS]
#: one built-in per kind in the suite (the suite's time budget); all of them:
#: SWARMKIT_CONFORMANCE=all python -m pytest tests/test_conformance.py
CHECKED = (
    BUILT_INS
    if os.environ.get("SWARMKIT_CONFORMANCE") == "all"
    else list({kind: (kind, name) for kind, name in reversed(BUILT_INS)}.values())
)


def test_every_kind_has_a_check_and_every_built_in_is_listed():
    kinds = {kind for kind, _, _ in REGISTRY.items()}
    assert kinds <= set(CHECKS), kinds - set(CHECKS)
    assert len(BUILT_INS) >= 30


@pytest.mark.parametrize(("kind", "name"), CHECKED, ids=lambda x: str(x))
def test_the_built_in_passes_its_conformance_check(kind, name):
    scenario, steps = base_for(kind, name)
    CHECKS[kind](name, scenario=scenario, steps=steps)


# kind -> (the broken component, what its check must say)
BROKEN = {
    "sensor": ("leaves-nan", "NaN"),
    "actuator": ("overshoot", "above world.max_speed"),
    "controller": ("loud", r"in \[-1, 1\]"),
    "selection": ("impure", "not deterministic"),  # picks from another generator
    "variation": ("in-place", "modified its input"),
    "task": ("generous", "not active"),
    "strategy": ("shared-ids", "one distinct id per robot"),
    "observer": ("forgetful", "resum"),
    "world": ("too-small", "outside bounds"),
    "body": ("odd-body", "even"),
    "marker": ("backwards", "innovation order"),
    "aggregate": ("zero-for-nothing", "NaN for an empty history"),
    "communication": ("talks-to-itself", "a robot and itself"),
}


def test_every_check_has_a_broken_component_it_fails():
    assert set(BROKEN) == set(CHECKS)


@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_the_check_fails_a_component_that_breaks_its_contract(kind):
    name, reason = BROKEN[kind]
    with pytest.raises(AssertionError, match=reason):
        CHECKS[kind](name, plugins=[broken.Plugin()])


@pytest.mark.parametrize("kind", sorted(broken.KERNEL_DISAGREES))
def test_the_check_fails_a_kernel_that_disagrees_with_its_batch_method(kind):
    with pytest.raises(AssertionError, match="kernel's .* differ from its batch"):
        CHECKS[kind](broken.KERNEL_DISAGREES[kind], plugins=[broken.Plugin()])


@pytest.mark.parametrize("kind", sorted(broken.ORDER_DEPENDENT))
def test_the_check_fails_a_kernel_whose_results_depend_on_the_robots_order(kind):
    with pytest.raises(AssertionError, match="visited in reverse order"):
        CHECKS[kind](broken.ORDER_DEPENDENT[kind], plugins=[broken.Plugin()])


def test_the_check_fails_per_robot_state_left_behind_by_a_renumbering():
    with pytest.raises(AssertionError, match="tally did not follow the robots"):
        CHECKS["task"]("forgets-its-robots", plugins=[broken.Plugin()])


def test_components_that_need_another_assembly_find_one_in_the_shipped_ones():
    needy = [b for b in BUILT_INS if not _fits_the_small_scenario(*b)]
    assert ("task", "collaborative-collection") in needy  # needs coloured items
    assert all(base_for(*b)[0] is not None for b in needy), [
        b for b in needy if base_for(*b)[0] is None
    ]
