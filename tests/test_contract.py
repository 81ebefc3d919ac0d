"""Contract pieces every component kind gets alike: evaluation starts and
ends for the robots concerned, and a component's own report measures."""

from __future__ import annotations

import numpy as np

import swarmkit
from swarmkit import testing


class PerEvaluation(swarmkit.Task):
    """Items collected per evaluation, reset when each evaluation starts."""

    name = "per-evaluation"
    Params = swarmkit.NoParams

    def setup(self, world):
        self.counts = np.zeros(world.n)
        self.starts = np.zeros(world.n, np.int64)
        self.ends: list[tuple[int, int, int]] = []  # (robot, generation, step)
        self.last_started = np.full(world.n, -1)

    def step(self, world, active):
        rewards = np.zeros(world.n)
        robots, items = world.item_contacts(active)
        rewards[robots] = 1.0
        world.remove_items(items)
        self.counts += rewards
        return rewards

    def evaluation_started(self, robots, step):
        self.counts[robots] = 0.0
        self.starts[robots] += 1
        self.last_started[robots] = step

    def evaluation_ended(self, evaluations):
        # the strategy's fitness of each ended evaluation is what we counted
        assert np.allclose(evaluations.fitness, self.counts[evaluations.robots])
        for r, g in zip(evaluations.robots, evaluations.generations, strict=True):
            self.ends.append((int(r), int(g), evaluations.step))


class Plugin:
    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return [PerEvaluation]


def test_a_task_hears_every_evaluation_start_and_end():
    from swarmkit.engine import Run
    from swarmkit.scenario import load_scenario

    reg = testing.registry(Plugin())
    data = testing.small_scenario(scenario__steps=700)
    data["task"] = {"type": "per-evaluation"}
    founders = testing.build_run(data, reg).task
    assert (founders.starts == 1).all() and (founders.last_started == 0).all()
    run = Run(load_scenario(data, registry=reg))
    run.execute()  # evaluation_ended checks each fitness against its count
    task = run.task
    ends = np.array(task.ends)
    assert len(ends) > run.n_robots  # several generations each
    for r in range(run.n_robots):
        generations = ends[ends[:, 0] == r, 1]
        assert generations.tolist() == list(range(len(generations)))
        # a robot is evaluating (one more start) or listening at the end
        assert task.starts[r] - len(generations) in (0, 1)


def test_components_without_the_methods_are_not_called():
    run = testing.build_run(testing.small_scenario())
    assert run._listeners == []  # no built-in needs them: no cost per event


class CountingObserver(swarmkit.Observer):
    """Samples a measure of its own (births so far), as any component may."""

    name = "counting-observer"
    Params = swarmkit.NoParams
    measure_meanings = {"births_so_far": ("genomes born so far", "genomes")}

    def __init__(self, params, rng):
        super().__init__(params, rng)
        self.births = 0  # the founders are born before swarmkit_run_start

    @swarmkit.hookimpl
    def swarmkit_births(self, run, births):
        self.births += len(births.ids)

    def sample(self):
        return {"births_so_far": float(self.births)}


class ClashingObserver(CountingObserver):
    name = "clashing-observer"

    def sample(self):
        return {"active_robots": 1.0}


class ObserverPlugin:
    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return [CountingObserver, ClashingObserver]


def test_an_observer_samples_measures_like_the_task_and_strategy(tmp_path):
    import h5py

    data = testing.small_scenario(scenario__steps=600, scenario__sample_every=100)
    data["observers"] = [{"type": "counting-observer"}]
    run = testing.run_small(
        data, tmp_path / "run.h5", testing.registry(ObserverPlugin())
    )
    births = run.samples()["births_so_far"]
    assert len(births) == 6 and births[0] >= 8  # the founders are births
    assert (np.diff(births) >= 0).all() and births[-1] > births[0]
    with h5py.File(run.path) as f:
        assert f["samples/births_so_far"].attrs["meaning"] == "genomes born so far"
        assert f["samples/births_so_far"].attrs["unit"] == "genomes"


def test_two_components_sampling_one_name_is_a_clear_error(tmp_path):
    data = testing.small_scenario(scenario__steps=200)
    data["observers"] = [{"type": "clashing-observer"}]
    from swarmkit.engine import Run
    from swarmkit.scenario import load_scenario

    run = Run(load_scenario(data, registry=testing.registry(ObserverPlugin())))
    try:
        run.execute()
    except Exception as exc:  # noqa: BLE001 - the message is what is tested
        message = str(exc)
    else:
        raise AssertionError("a repeated measure name was accepted")
    assert "clashing-observer" in message and "'active_robots'" in message
    assert "unique" in message
