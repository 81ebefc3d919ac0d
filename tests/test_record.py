"""Recorded behaviour: frames in the run file, what they hold, the route any
observer uses for its own datasets, and recordings read back with checks."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

import swarmkit
from swarmkit import RunFileError, testing


class Witness:
    """Captures world.pos and genome ids at given steps, independently."""

    def __init__(self, every):
        self.every, self.seen = every, {}

    @swarmkit.hookimpl
    def swarmkit_run_start(self, run):
        self.seen[run.step] = (run.world.pos.copy(), run.strategy.genome_ids.copy())
        run.call_every(self.every, self.capture)

    def capture(self, run, step):
        self.seen[step] = (run.world.pos.copy(), run.strategy.genome_ids.copy())


def test_frames_hold_what_the_world_held_at_those_steps(tmp_path, small):
    small["record"] = {"every": 40}
    witness = Witness(40)
    path = swarmkit.run(small, out=tmp_path, observers=[witness])
    rec = swarmkit.load(path).recording()
    assert rec.steps.tolist() == list(range(0, 401, 40))
    assert rec.n_robots == 8 and rec.n_items == 12
    assert set(rec.series) >= {"pose", "genome", "fitness", "item_pos", "item_active"}
    for i, step in enumerate(rec.steps.tolist()):
        frame = rec.frame(i)
        pos, genomes = witness.seen[step]
        np.testing.assert_allclose(frame["pose"][:, :2], pos, rtol=1e-6)
        assert np.array_equal(frame["genome"], genomes)
        assert frame["item_active"].dtype == bool
    assert rec.scene["segments"].shape[1] == 4 and rec.scene["robot_radius"] > 0
    assert rec.scene["bounds"].tolist() == [0.0, 0.0, 200.0, 200.0]


def test_auto_interval_records_about_the_frames_asked(tmp_path, small):
    small["record"] = {"frames": 16}
    rec = swarmkit.load(swarmkit.run(small, out=tmp_path)).recording()
    assert rec.scene["every"] == 25 and rec.n_frames == 17  # frames 0..400
    small["record"] = {"frames": 1000}  # would be every 0.4 steps: 10 at least
    rec = swarmkit.load(swarmkit.run(small, out=tmp_path / "b")).recording()
    assert rec.scene["every"] == 10 and rec.n_frames == 41


def test_per_robot_states_are_recorded_through_the_contract(tmp_path):
    from swarmkit.runner import prepare_scenario

    sc = prepare_scenario(
        Path(__file__).resolve().parent.parent
        / "scenarios/collaborative-foraging.toml",
        steps=200,
        overrides=["robot.count=20", "world.items.count=20", "record.every=50"],
    )
    from swarmkit.runner import execute

    path = execute(sc, out=tmp_path).path
    rec = swarmkit.load(path).recording()
    assert "state.led" in rec.series
    led = rec.frames()["state.led"]
    assert led.shape == (5, 20) and led.min() >= 0 and led.max() < 8


def test_no_recording_is_a_clear_error(tmp_path, small):
    small["record"] = {"every": 0}
    run = swarmkit.load(swarmkit.run(small, out=tmp_path))
    with h5py.File(run.path) as f:
        assert "record" not in f.get("plugins", {})  # (the strategy writes there)
    with pytest.raises(RunFileError, match="has no recording"):
        run.recording()
    with pytest.raises(KeyError, match="no /plugins/record"):
        run.plugin_data("record")


class Counter(swarmkit.Observer):
    """A third-party observer writing its own datasets through run.output."""

    name = "event-counter"
    transient = frozenset({"group", "per_sample"})  # run-file handles

    def __init__(self, params, rng):
        super().__init__(params, rng)
        self.births = 0

    @swarmkit.hookimpl
    def swarmkit_run_start(self, run):
        if run.output is None:
            return
        self.group = run.output.group("event-counter")
        self.per_sample = self.group.series("births", np.int64, meaning="births")
        if run.resumed_from is None:
            self.group.write("robots", np.arange(run.n_robots))
        self.group.attrs["what"] = "births per sample"

    @swarmkit.hookimpl
    def swarmkit_births(self, run, births):
        self.births += len(births.ids)

    @swarmkit.hookimpl
    def swarmkit_sample(self, run, step, measures):
        if run.output is not None:
            self.per_sample.append(np.array([self.births], np.int64))


class CounterPlugin:
    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return [Counter]


def test_a_third_party_observer_writes_and_reads_back_its_datasets(tmp_path, small):
    small["observers"] = [{"type": "event-counter"}]
    registry = testing.registry(CounterPlugin())
    run = testing.run_small(small, tmp_path / "run.h5", registry=registry)
    data = run.plugin_data("event-counter")
    assert data["attrs"]["what"] == "births per sample"
    assert data["datasets"]["robots"].tolist() == list(range(8))
    births = data["datasets"]["births"]
    assert len(births) == len(run.samples()["step"])
    assert births[-1] == run.genomes_born and (np.diff(births) >= 0).all()
    testing.check_resume(small, tmp_path / "resume", registry=registry)


@pytest.fixture
def recorded(tmp_path, small):
    small["record"] = {"every": 50}
    return swarmkit.run(small, out=tmp_path / "good")


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda g: g["pose"].resize(2**40, axis=0), "declares"),
        (lambda g: g.__delitem__("segments"), "segments"),
        (lambda g: g["step"].__setitem__(slice(0, 2), [5, 5]), "not increasing"),
        (lambda g: g["genome"].resize(3, axis=0), "frames, step has"),
        (lambda g: g.attrs.__setitem__("bounds", [1.0, 2.0]), "bounds"),
        (lambda g: g.attrs.__setitem__("robot_radius", -1.0), "robot_radius"),
    ],
)
def test_a_damaged_recording_is_named(recorded, tmp_path, mutate, message):
    bad = tmp_path / "bad.h5"
    shutil.copy(recorded, bad)
    with h5py.File(bad, "a") as f:
        mutate(f["plugins/record"])
    with pytest.raises(RunFileError, match=message):
        swarmkit.load(bad).recording()


def test_call_every_falls_on_multiples_and_refuses_zero(small):
    run = testing.build_run(small)
    calls = []
    run.call_every(30, lambda r, step: calls.append(step))
    with pytest.raises(ValueError, match="steps >= 1"):
        run.call_every(0, print)
    run.status = "running"
    run._loop()
    assert calls == list(range(30, 401, 30))


def test_periodic_flushes_write_whole_chunks_and_waste_no_space(tmp_path, monkeypatch):
    """A flush at every sample must not rewrite the recording's partial
    chunk each time (every rewrite left the old copy as dead space)."""
    import h5py

    from swarmkit.store import writer

    monkeypatch.setattr(writer.RunWriter.__init__, "__defaults__", (0.0,))
    data = testing.small_scenario(scenario__steps=4000, scenario__sample_every=20)
    data["record"] = {"every": 20}
    sizes, stored = {}, 0
    for every in (20, 0):
        data["record"]["every"] = every
        path = swarmkit.run(data, out=tmp_path / str(every))
        sizes[every] = path.stat().st_size
        if every:
            with h5py.File(path) as f:
                group = f["plugins/record"]
                assert len(group["step"]) == 201  # every frame reached the file
                stored = sum(d.id.get_storage_size() for d in group.values())
    # the growth is the recording's own data plus a few KB of metadata per
    # dataset, not 200 rewritten copies of it
    assert sizes[20] - sizes[0] < stored + 8 * 4096
