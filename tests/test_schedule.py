"""`[[schedule]]`: parsing and validation, firing times, the run-file record."""

from __future__ import annotations

import tomllib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmkit import ScenarioError, hookimpl, testing
from swarmkit.engine import Run
from swarmkit.scenario import load_scenario
from swarmkit.schedule import ScheduleEntry, Scheduler
from swarmkit.store import RunWriter


def with_schedule(*entries, **changes) -> dict:
    data = testing.small_scenario(**changes)
    data["schedule"] = list(entries)
    return data


def error_of(data) -> str:
    with pytest.raises(ScenarioError) as exc:
        load_scenario(data)
    return str(exc.value)


PRESSURE = {"at": [100], "set": {"evolution.selection.pressure": 0.25}}


def test_a_valid_schedule_is_resolved_to_its_component_and_parameter():
    scenario = load_scenario(with_schedule(PRESSURE))
    (entry,) = scenario.schedule
    (change,) = entry.changes
    assert (change.role, change.path, change.values) == (
        "evolution.selection",
        ("pressure",),
        (0.25,),
    )
    # the resolved scenario keeps the schedule and loads back to the same one
    again = load_scenario(tomllib.loads(scenario.to_toml()))
    assert again.schedule == scenario.schedule


@pytest.mark.parametrize(
    ("entry", "key", "words"),
    [
        ({"at": 5, "every": 5, "set": {}}, "schedule.0", "exactly one of"),
        ({"every": 0, "set": {}}, "schedule.0.every", "positive integer"),
        ({"at": [50, 20], "set": {}}, "schedule.0.at", "increasing"),
        ({"at": 5, "when": 3}, "schedule.0.when", "not a schedule key"),
        ({"at": 5, "unit": "hours", "set": {}}, "schedule.0.unit", "steps"),
        ({"at": 5}, "schedule.0", "needs a `set` or a `cycle`"),
        (
            {"at": 5, "set": {"world.width": 300.0}},
            "schedule.0.set.world.width",
            "cannot change during a run",
        ),
        (
            {"at": 5, "set": {"evolution.selection.pressure": 2.0}},
            "schedule.0.set.evolution.selection.pressure",
            "invalid",
        ),
        (
            {"at": 5, "set": {"task.type": "regression"}},
            "schedule.0.set.task.type",
            "type",
        ),
        (
            {"at": 5, "cycle": {"evolution.variation.sigma": 0.1}},
            "schedule.0.cycle.evolution.variation.sigma",
            "array",
        ),
        ({"at": 5, "set": {"scenario.seed": 3}}, "schedule.0.set.scenario.seed", ""),
    ],
)
def test_bad_schedules_name_the_file_and_the_key(entry, key, words):
    message = error_of(with_schedule(entry))
    assert "<scenario dict>" in message and key in message and words in message


def test_the_error_for_a_fixed_parameter_lists_what_may_change():
    message = error_of(with_schedule({"at": 5, "set": {"world.width": 300.0}}))
    assert "allows changing only: none" in message
    message = error_of(
        with_schedule({"at": 5, "set": {"evolution.evaluation_steps": 30}})
    )
    assert "evaluation_steps" in message


class Pressure:
    """Records the tournament pressure in force at every sample."""

    def __init__(self):
        self.seen: dict[int, float] = {}
        self.fired: list[tuple[int, dict]] = []

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        self.seen[step] = run.components["evolution.selection"].params.pressure

    @hookimpl
    def swarmkit_schedule(self, run, step, changes):
        self.fired.append((step, changes))


def run_with(data, tmp_path=None):
    recorder = Pressure()
    observers = [recorder]
    if tmp_path is not None:
        observers.append(RunWriter(tmp_path / "run.h5"))
    Run(load_scenario(data), observers=observers).execute()
    return recorder


def test_a_change_holds_from_the_step_after_the_one_it_names(tmp_path):
    data = with_schedule(
        {"at": [7], "set": {"evolution.selection.pressure": 0.25}},
        {"every": 10, "start": 12, "cycle": {"evolution.variation.sigma": [0.1, 0.2]}},
        scenario__steps=40,
        scenario__sample_every=1,
    )
    recorder = run_with(data, tmp_path)
    assert all(recorder.seen[t] == 1.0 for t in range(1, 8))
    assert all(recorder.seen[t] == 0.25 for t in range(8, 41))
    assert [s for s, _ in recorder.fired] == [7, 12, 22, 32]
    sigmas = [c["evolution.variation.sigma"] for s, c in recorder.fired if s != 7]
    assert sigmas == [0.1, 0.2, 0.1]
    from swarmkit import load

    assert load(tmp_path / "run.h5").schedule() == [
        (7, "evolution.selection.pressure", 0.25),
        (12, "evolution.variation.sigma", 0.1),
        (22, "evolution.variation.sigma", 0.2),
        (32, "evolution.variation.sigma", 0.1),
    ]


def test_generations_count_what_every_robot_completed(tmp_path):
    data = with_schedule(
        {"at": 2, "unit": "generations", "set": {"evolution.selection.pressure": 0.5}},
        scenario__sample_every=1,
    )
    recorder = run_with(data, tmp_path)
    from swarmkit import load

    run = load(tmp_path / "run.h5")
    ((step, _),) = recorder.fired
    # the first step at which every robot's generation 1 (0-based) has ended
    assert step == _second_end(run)
    assert recorder.seen[step] == 1.0 and recorder.seen[step + 1] == 0.5


def _second_end(run) -> int:
    e = run._eval
    ends = [e["step"][(e["robot"] == r) & (e["generation"] == 1)][0] for r in range(8)]
    return max(ends)


@given(
    every=st.integers(1, 20),
    start=st.integers(1, 30),
    steps=st.lists(st.integers(1, 5), min_size=1, max_size=60),
    n_values=st.integers(1, 3),
)
def test_every_fires_once_per_period_and_cycles_its_values(
    every, start, steps, n_values
):
    from swarmkit.schedule import Change

    change = Change("k", "task", ("v",), tuple(range(n_values)), tuple(range(n_values)))
    entry = ScheduleEntry("steps", (), every, start, (change,), {})
    scheduler = Scheduler((entry,))
    now, fired = 0, []
    for dt in steps:  # time may jump (e.g. generations)
        now += dt
        fired += [(now, k) for _, k in scheduler.due(now, None)]
    due_times = [t for t in range(start, now + 1, every)]
    assert len(fired) == len(due_times)
    assert [k for _, k in fired] == [i % n_values for i in range(len(fired))]
    # each firing happens at the first check at or after its time
    assert all(t >= d for (t, _), d in zip(fired, due_times, strict=True))
