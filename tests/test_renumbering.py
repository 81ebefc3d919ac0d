"""Robots renumbered in grid order during a run (`swarmkit.renumbering`)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmkit import Sensor, geometry, hookimpl, renumbering, testing
from swarmkit.engine import Run
from swarmkit.renumbering import Renumbering
from swarmkit.scenario import load_scenario


@pytest.fixture
def large(monkeypatch):
    """Every grid counts as large, and runs renumber every 7 steps."""
    monkeypatch.setattr(geometry, "LARGE_GRID_CELLS", 0)
    monkeypatch.setattr(renumbering, "EVERY", 7)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40).flatmap(lambda n: st.permutations(range(n))), st.data())
def test_rows_move_once_and_robot_indices_map_to_new_slots(order, data):
    n = len(order)
    rows = np.arange(n * 3, dtype=float).reshape(n, 3)
    held = np.array(data.draw(st.lists(st.integers(-1, n - 1), min_size=1)))
    before_rows, before_held = rows.copy(), held.copy()
    r = Renumbering(np.array(order))
    r.rows(rows, rows, None)  # the same array twice (two components share it)
    r.values(held, held)
    assert np.array_equal(rows, before_rows[order])
    for old, new in zip(before_held, held, strict=True):
        # the robot an entry names is the same robot, in its new slot
        assert new == -1 if old == -1 else order[new] == old


def test_overlapping_views_and_wrong_shapes_are_refused():
    a = np.zeros((6, 2))
    r = Renumbering(np.arange(6)[::-1])
    r.rows(a)
    with pytest.raises(ValueError, match="overlap"):
        r.rows(a[:, :1])
    with pytest.raises(ValueError, match="first axis"):
        r.rows(np.zeros(5))


def _shipped(name: str, robots: int, steps: int) -> dict:
    from tests.test_kernels import _shipped as shipped

    data = shipped(name, steps, robots)
    data["record"] = {"every": 0}
    return data


@pytest.mark.parametrize(
    "name",
    [
        "selection-pressure",
        "selection-pressure-listen-and-evaluate",
        "collaborative-foraging",
        "quickstart",
    ],
)
def test_the_shipped_mEDEA_scenarios_follow_their_robots(name, large):
    """Every component's per-robot state moves with its robot, set up and
    after steps (with lists filled and evaluations under way)."""
    data = _shipped(name, robots=40, steps=200)
    run = Run(load_scenario(data))
    run.execute()
    assert renumbering.interval(run) == 7
    testing.check_renumbering(run, seed=1)


def _recorded(data, path):
    data["record"] = {"every": 1}
    d = testing.datasets(testing.run_small(data, path).path)
    return d


def test_a_renumbered_run_keeps_each_robot_its_own(large, tmp_path):
    """In the file robot r stays robot r: it never moves farther than its
    speed in a step, and its genome changes only where a birth by robot r
    says so; and the robots were renumbered."""
    data = testing.small_scenario(robot__count=30)
    data["scenario"]["steps"] = 300
    run = Run(load_scenario(data))
    run.execute()
    assert not np.array_equal(run.world.robot_id, np.arange(30))
    d = _recorded(data, tmp_path / "r.h5")
    pose = d["plugins/record/pose"]
    step = np.hypot(*np.diff(pose[:, :, :2], axis=0).transpose(2, 0, 1))
    assert step.max() <= 4.0 + 1e-4  # max_speed of the small scenario
    genome = d["plugins/record/genome"]
    births = set(zip(d["lineage/robot"].tolist(), d["lineage/genome"].tolist(),
                     strict=True))  # fmt: skip
    changed = np.argwhere(np.diff(genome, axis=0) != 0)
    assert len(changed) > 20
    assert all((r, genome[f + 1, r]) in births for f, r in changed)
    assert np.array_equal(d["lineage/final"], genome[-1])
    selections = d["plugins/medea/selections"]
    assert set(selections[:, 1].tolist()) <= set(range(30))


def test_renumbered_runs_agree_across_paths_and_resume(large, tmp_path, monkeypatch):
    """Fused steps and step-by-step Python renumber at the same steps and
    write the same file; a run stopped part-way and resumed does too."""
    data = testing.small_scenario(robot__count=30)
    data["scenario"]["steps"] = 240  # 34 renumberings
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")
    fused = testing.datasets(testing.run_small(data, tmp_path / "f.h5").path)
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "0")
    stepped = testing.datasets(testing.run_small(data, tmp_path / "s.h5").path)
    assert fused.keys() == stepped.keys()
    for key in fused:
        np.testing.assert_array_equal(fused[key], stepped[key], err_msg=key)
    monkeypatch.setenv("SWARMKIT_RENUMBER", "0")
    plain = testing.datasets(testing.run_small(data, tmp_path / "p.h5").path)
    assert not np.array_equal(plain["lineage/robot"], fused["lineage/robot"])
    monkeypatch.delenv("SWARMKIT_RENUMBER")
    data["scenario"]["sample_every"] = 20
    testing.check_resume(data, tmp_path / "resume")


class _Reads:
    """An observer that does not say it follows robot ids."""

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        pass


class _Silent(Sensor):
    """A third party's sensor that does not declare its per-robot state."""

    name = "silent"
    width = 1

    def setup(self, world) -> None:
        self.last = np.zeros(world.n)

    def read(self, world, out) -> None:
        out[:, 0] = self.last


class _SilentPlugin:
    @hookimpl
    def swarmkit_register_components(self):
        return [_Silent]


def test_only_runs_whose_parts_all_follow_robot_ids_are_renumbered(large, monkeypatch):
    from swarmkit_plugins.foraging import ItemCollection

    data = testing.small_scenario(robot__count=20)
    assert renumbering.interval(testing.build_run(data)) == 7
    run = testing.build_run(data, observers=[_Reads()])
    assert renumbering.interval(run) == 0
    silent = testing.small_scenario(robot__count=20)
    silent["sensors"].append({"type": "silent"})
    reg = testing.registry(_SilentPlugin())
    assert renumbering.interval(testing.build_run(silent, reg)) == 0
    monkeypatch.setenv("SWARMKIT_RENUMBER", "0")
    assert renumbering.interval(testing.build_run(data)) == 0
    monkeypatch.delenv("SWARMKIT_RENUMBER")
    monkeypatch.setattr(ItemCollection, "robots_by_index", True)
    assert renumbering.interval(testing.build_run(data)) == 0
    monkeypatch.setattr(ItemCollection, "robots_by_index", False)
    monkeypatch.setattr(geometry, "LARGE_GRID_CELLS", 1 << 40)  # a small grid
    assert renumbering.interval(testing.build_run(data)) == 0


def test_renumbered_every_interval_but_not_after_the_last_step(large, monkeypatch):
    """Nothing follows the last step (as with its checkpoint): a run of
    three intervals renumbers after the first two."""
    from swarmkit import engine

    at = []

    def counted(run):
        at.append(run.step)
        return renumbering.renumber(run)

    monkeypatch.setattr(engine, "renumber", counted)
    for fused in ("1", "0"):
        monkeypatch.setenv("SWARMKIT_FUSED_STEPS", fused)
        at.clear()
        data = testing.small_scenario(robot__count=20)
        data["scenario"]["steps"] = 21
        Run(load_scenario(data)).execute()
        assert at == [7, 14], fused


def test_the_engine_tells_the_world_whether_it_renumbers(large, monkeypatch):
    """A renumbered run's cast visits the robots in index order: the world
    is told before the steps, and a run that is not renumbered is told so."""
    from swarmkit.world import World

    told = []
    tell = World.robots_renumbered

    def recorded(world, renumbered):
        told.append(renumbered)
        tell(world, renumbered)

    monkeypatch.setattr(World, "robots_renumbered", recorded)
    data = testing.small_scenario(robot__count=20)
    data["scenario"]["steps"] = 10
    run = Run(load_scenario(data))
    run.execute()
    assert told == [True] and run.world.kernel_epoch > 0
    monkeypatch.setenv("SWARMKIT_RENUMBER", "0")
    told.clear()
    Run(load_scenario(data)).execute()
    assert told == [False]
