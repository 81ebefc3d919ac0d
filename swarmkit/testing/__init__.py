"""The conformance kit: what swarmkit's own tests and plugin authors use.

- `registry(*plugins)`: a fresh registry of swarmkit's built-ins plus the
  given plugin modules or objects (no other installed plugin leaks in);
- `small_scenario(**changes)`, `small_odneat_scenario(**changes)`: tiny
  valid scenario dicts (dotted keys change values), quick enough for any
  test;
- `build_run(scenario)`: a `Run` with every component set up, not stepped;
  `run_small(scenario, path)`: run it into `path`, return the `RunData`;
- one check per component kind — `check_sensor`, `check_actuator`,
  `check_controller`, `check_selection`, `check_variation`, `check_task`,
  `check_strategy`, `check_observer`, `check_world`, `check_marker`,
  `check_aggregate`, `check_communication`, `check_body` — each puts the
  component into a small scenario and checks its parameters, its contract, batching,
  determinism and its checkpoint (see `swarmkit.testing.conformance`),
  raising AssertionError with a reason;
- `datasets(path)`: every dataset of a run file, to compare two runs;
- `check_renumbering(run)`: renumber a run's robots in a random order and
  assert every component's per-robot state followed (`robot_rows`,
  `robot_values`, `renumber_robots`; see `swarmkit.renumbering`);
- `check_resume(scenario, folder)`: stop a run part-way (as Ctrl-C would),
  resume it, and assert the file equals an uninterrupted run's — every
  component's `checkpoint_state()` / `restore_state()` at work.

Example, in a plugin's own test suite::

    from swarmkit import testing
    import my_plugin

    def test_my_sensor_conforms():
        testing.check_sensor("my-sensor", plugins=[my_plugin])
"""

from .conformance import (
    check_actuator,
    check_aggregate,
    check_body,
    check_communication,
    check_controller,
    check_marker,
    check_observer,
    check_selection,
    check_sensor,
    check_strategy,
    check_task,
    check_variation,
    check_world,
)
from .renumbering import check_renumbering
from .resume import check_resume
from .scenarios import (
    SMALL,
    SMALL_ODNEAT,
    build_run,
    datasets,
    fused_passes,
    registry,
    run_small,
    small_odneat_scenario,
    small_scenario,
)

__all__ = [
    "SMALL",
    "SMALL_ODNEAT",
    "build_run",
    "check_actuator",
    "check_body",
    "check_aggregate",
    "check_communication",
    "check_controller",
    "check_marker",
    "check_observer",
    "check_renumbering",
    "check_resume",
    "check_selection",
    "check_sensor",
    "check_strategy",
    "check_task",
    "check_variation",
    "check_world",
    "datasets",
    "fused_passes",
    "registry",
    "run_small",
    "small_odneat_scenario",
    "small_scenario",
]
