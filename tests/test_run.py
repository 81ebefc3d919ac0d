"""Whole runs through the Python API: determinism, the run file, lineage."""

from __future__ import annotations

import gc
import weakref

import h5py
import networkx as nx
import numpy as np
import pytest

import swarmkit
from swarmkit import RunFailed, RunFileError, RunInterrupted, testing


def same(a, b) -> bool:
    """Equal arrays, NaN equal to NaN (e.g. the founders' parent fitness)."""
    a, b = np.asarray(a), np.asarray(b)
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def datasets(path) -> dict:
    out = {}
    with h5py.File(path) as f:
        f.visititems(
            lambda name, obj: (
                out.__setitem__(name, obj[()])
                if isinstance(obj, h5py.Dataset)
                else None
            )
        )
    return out


def test_run_returns_the_file_and_load_reads_it(tmp_path, small):
    path = swarmkit.run(small, out=tmp_path)
    assert path == tmp_path / "small-seed1.h5" and path.exists()
    assert (tmp_path / "small-seed1.toml").exists()  # resolved scenario beside it
    run = swarmkit.load(path)
    assert run.status == "complete"
    assert run.scenario["robot"]["count"] == 8
    assert run.scenario["evolution"]["selection"]["type"] == "tournament"
    rf = run.robot_fitness
    assert rf.shape[1] == 8 and rf.shape[0] >= 2
    sf = run.swarm_fitness
    assert sf.ndim == 1 and len(sf) >= 2
    np.testing.assert_allclose(sf, rf[: len(sf)].sum(axis=1))
    assert not np.isnan(rf[: len(sf)]).any()
    assert run.attrs["steps_done"] == 400
    samples = run.samples()
    assert samples["step"].tolist() == list(range(50, 401, 50))
    assert samples["items_collected"].sum() == run.summary["items collected"]


def test_phylogeny_and_genomes(tmp_path, small):
    run = swarmkit.load(swarmkit.run(small, out=tmp_path))
    g = run.phylogeny()
    assert isinstance(g, nx.DiGraph) and nx.is_directed_acyclic_graph(g)
    assert g.number_of_nodes() == run.genomes_born
    founders = [n for n in g if g.in_degree(n) == 0]
    assert len(founders) == 8
    for node, data in g.nodes(data=True):
        assert set(data) == {"robot", "birth_step", "fitness", "parent_fitness"}
        for parent in g.predecessors(node):
            assert g.nodes[parent]["birth_step"] <= data["birth_step"]
        if node not in founders:
            assert g.in_degree(node) == 1
    evaluated = [n for n, d in g.nodes(data=True) if not np.isnan(d["fitness"])]
    assert len(evaluated) >= 16
    genome = run.genome(founders[0])
    assert genome.shape == (38,) and np.abs(genome).max() <= 1
    child = next(iter(g.successors(founders[0])), None)
    if child is not None:
        assert np.abs(run.genome(child)).max() <= 5  # reflected into [-5, 5]
    with pytest.raises(KeyError):
        run.genome(10**9)


def test_same_seed_identical_datasets_different_seed_differs(tmp_path, small):
    a = datasets(swarmkit.run(small, out=tmp_path / "a"))
    b = datasets(swarmkit.run(small, out=tmp_path / "b"))
    assert a.keys() == b.keys()
    for key in a:
        assert same(a[key], b[key]), key
    c = datasets(swarmkit.run(small, out=tmp_path / "c", seed=2))
    assert not np.array_equal(a["genomes/values"], c["genomes/values"])
    assert not np.array_equal(a["evaluations/fitness"], c["evaluations/fitness"])


def test_overrides_and_steps(tmp_path, small):
    path = swarmkit.run(
        small, out=tmp_path, steps=120, overrides={"evolution.selection.pressure": 0.5}
    )
    run = swarmkit.load(path)
    assert run.attrs["steps_done"] == 120
    assert run.scenario["evolution"]["selection"]["pressure"] == 0.5


def test_failing_plugin_keeps_the_file_with_status_failed(tmp_path, small):
    small["scenario"]["plugins"] = ["failing_plugin"]
    small["task"] = {"type": "failing-task", "at_step": 120}
    with pytest.raises(RunFailed) as info:
        swarmkit.run(small, out=tmp_path)
    assert "task 'failing-task'" in str(info.value)
    assert "plugin 'failing_plugin'" in str(info.value)
    assert "the sensor fell off" in str(info.value)
    run = swarmkit.load(info.value.path)
    assert run.status == "failed"
    assert "the sensor fell off" in run.attrs["error"]
    assert run.genomes_born >= 8  # what was logged before the failure is there


def test_interrupt_closes_the_file_as_interrupted(tmp_path, small):
    small["scenario"]["plugins"] = ["failing_plugin"]
    small["task"] = {"type": "failing-task", "at_step": 130, "interrupt": True}
    with pytest.raises(RunInterrupted) as info:
        swarmkit.run(small, out=tmp_path)
    run = swarmkit.load(info.value.path)
    assert run.status == "interrupted"
    assert run.attrs["steps_done"] == 129
    assert len(run.samples()["step"]) == 2


def test_load_rejects_foreign_and_truncated_files(tmp_path, small):
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = [1, 2, 3]
    with pytest.raises(RunFileError, match="not a swarmkit run file"):
        swarmkit.load(foreign)
    good = swarmkit.run(small, out=tmp_path)
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(good.read_bytes()[:3000])
    with pytest.raises(RunFileError, match="truncated"):
        swarmkit.load(truncated)
    text = tmp_path / "text.h5"
    text.write_text("hello")
    with pytest.raises(RunFileError):
        swarmkit.load(text)
    with pytest.raises(RunFileError, match="no such run file"):
        swarmkit.load(tmp_path / "missing.h5")


def test_conformance_build_run(small):
    run = testing.build_run(small)
    assert run.world.pos.shape == (8, 2)


def test_disc_communication_spreads_genomes(tmp_path, small):
    small["communication"] = {"type": "disc", "radius": 400.0}  # everyone hears all
    small["evolution"] = {"type": "vanilla-ee", "evaluation_steps": 50,
                          "selection": {"type": "random"}}  # fmt: skip
    run = testing.build_run(small)
    senders, receivers = run.communication.pairs(run.world)
    assert len(senders) == 8 * 7  # every ordered pair, both directions
    assert not (senders == receivers).any()
    for t in range(1, 50):
        run.strategy.step(t, np.zeros(8), senders, receivers)
    assert all(len(run.strategy.lists.as_dict(r)) == 7 for r in range(8))


def test_every_dataset_says_what_it_means(tmp_path):
    """docs/hdf5-format.md promises `meaning` and `unit` on every dataset."""
    import h5py

    from swarmkit import testing as kit

    for data in (kit.small_scenario(), _odneat_small()):
        path = swarmkit.run(data, out=tmp_path / data["scenario"]["name"])
        missing = []
        with h5py.File(path) as f:

            def visit(name, obj, missing=missing):  # None: the visit goes on
                if isinstance(obj, h5py.Dataset) and not (
                    "meaning" in obj.attrs and "unit" in obj.attrs
                ):
                    missing.append(name)

            f.visititems(visit)
            assert f["samples/items_collected" if "items_collected" in f["samples"]
                     else "samples/active_robots"].attrs["meaning"]  # fmt: skip
        assert missing == [], f"{path.name}: no meaning/unit on {missing}"


def _odneat_small() -> dict:
    from test_odneat import odneat_scenario

    return odneat_scenario(scenario__steps=200)


def test_the_progress_rate_counts_from_the_first_sample(tmp_path, monkeypatch):
    """The steps before the first sample include compiling the kernels: the
    rate and ETA must not count them (a 10 s run once read ETA 29:16)."""
    import io
    import re

    from swarmkit_plugins.progress import Progress

    stream = io.StringIO()
    monkeypatch.setattr(Progress, "stream", stream)
    data = testing.small_scenario(scenario__steps=2000, scenario__sample_every=100)
    data["observers"] = [{"type": "progress"}]
    swarmkit.run(data, out=tmp_path)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 11 and "starting (compiling kernels)" in lines[0]
    assert lines[-1].startswith("[####################] 100% 2000/2000 steps")
    for line in lines[1:]:
        rate, minutes, seconds = re.search(
            r"([\d,]+) steps/s  ETA (\d+):(\d\d)", line
        ).groups()
        step = int(re.search(r"(\d+)/2000 steps", line).group(1))
        eta = int(minutes) * 60 + int(seconds)
        expected = (2000 - step) / float(rate.replace(",", ""))
        assert abs(eta - expected) <= 1 + 0.01 * expected  # the rate is rounded


class _WorldSpy:
    """Keeps a weak reference to each run's world."""

    def __init__(self):
        self.worlds = []

    @swarmkit.hookimpl
    def swarmkit_run_start(self, run):
        self.worlds.append(weakref.ref(run.world))


@pytest.mark.parametrize("collect_from", [0, 10**9])
def test_a_large_finished_run_frees_its_world_before_the_call_returns(
    tmp_path, small, monkeypatch, collect_from
):
    # a run is a reference cycle; from COLLECT_FROM robots its world must
    # not wait for the collector's next full pass (off here: only the
    # runner's own collection counts), below it it may
    from swarmkit import runner

    monkeypatch.setattr(runner, "COLLECT_FROM", collect_from)
    spy = _WorldSpy()
    enabled = gc.isenabled()
    gc.disable()
    try:
        swarmkit.run(small, out=tmp_path, observers=[spy])
        alive = spy.worlds[0]() is not None
    finally:
        if enabled:
            gc.enable()
    assert alive == (collect_from > 8)
