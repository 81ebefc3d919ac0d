"""The embodied-evolution strategies (thesis Alg. 4.1, notes §1.1-1.2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import swarmkit
from swarmkit import testing
from swarmkit_plugins.medea import EVALUATING, INACTIVE, LISTENING


def make(strategy, **params):
    scenario = testing.small_scenario()
    scenario["evolution"] = {"type": strategy, **params}
    return testing.build_run(scenario)


def step(run, t, senders=(), receivers=(), rewards=None):
    rewards = np.zeros(run.n_robots) if rewards is None else rewards
    return run.strategy.step(
        t, rewards, np.array(senders, np.int64), np.array(receivers, np.int64)
    )


def test_local_list_deduplicates_by_genome_id_latest_fitness_wins():
    run = make("vanilla-ee", evaluation_steps=50)
    s = run.strategy
    rewards = np.zeros(run.n_robots)
    rewards[1] = 2.0
    step(run, 1, [1, 1], [0, 0], rewards)  # the same genome twice in one step
    step(run, 2, [1], [0], rewards)  # and again, fitter now
    entries = s.lists.as_dict(0)
    assert list(entries) == [int(s.ids[1])]
    assert entries[int(s.ids[1])][0] == 4.0  # the sender's current fitness
    assert np.array_equal(entries[int(s.ids[1])][1], s.genomes[1])  # a copy


def test_self_insemination_and_list_emptied_each_generation():
    run = make("vanilla-ee", evaluation_steps=5)
    s = run.strategy
    own = s.ids.copy()
    for t in range(1, 5):
        assert step(run, t).births is None
    events = step(run, 5)
    # nobody received anything: every parent is the robot's own genome
    parents = [p[0] for p in events.births.parents]
    assert parents == own[events.births.robots].tolist()
    assert all(not s.lists.as_dict(r) for r in range(run.n_robots))
    assert set(events.births.ids.tolist()).isdisjoint(own.tolist())
    assert (s.generation == 1).all()
    assert events.evaluations.generations.tolist() == [0] * run.n_robots


def test_selection_uses_the_list_including_the_own_genome():
    run = make(
        "vanilla-ee",
        evaluation_steps=3,
        selection={"type": "tournament", "pressure": 1.0},
    )
    rewards = np.zeros(run.n_robots)
    rewards[2] = 10.0  # robot 2 is the fittest and meets robot 0
    step(run, 1, [2], [0], rewards)
    step(run, 2, [], [], None)
    events = step(run, 3)
    parent_of = dict(
        zip(
            events.births.robots.tolist(),
            (p[0] for p in events.births.parents),
            strict=True,
        )
    )
    assert parent_of[0] == parent_of[2]  # robot 0 copied robot 2's genome
    child = events.births.genomes[events.births.robots.tolist().index(0)]
    assert child.shape == (run.controller.genome_size,)


def test_two_phase_evaluating_robots_do_not_store_listeners_do_not_send():
    run = make(
        "two-phase-medea", evaluation_steps=10, evaluation_jitter=0, listening_steps=4
    )
    s = run.strategy
    for t in range(1, 10):
        step(run, t, [1], [0])  # both evaluating: nothing is stored
    assert not s.lists.as_dict(0)
    events = step(run, 10)
    assert events.evaluations is not None and events.births is None
    assert (s.phase == LISTENING).all() and not s.active.any()
    step(run, 11, [1], [0])  # sender listening: not broadcast
    assert not s.lists.as_dict(0)
    events = step(run, 14)
    assert events.births is not None and (s.phase == EVALUATING).all()


def test_two_phase_listener_stores_genomes_of_evaluating_robots():
    run = make(
        "two-phase-medea", evaluation_steps=10, evaluation_jitter=0, listening_steps=4
    )
    s = run.strategy
    s.deadline[1] = 1000  # robot 1 keeps evaluating
    s._next_due = int(s.deadline.min())
    for t in range(1, 11):
        step(run, t)
    assert s.phase[0] == LISTENING and s.phase[1] == EVALUATING
    step(run, 11, [1], [0])
    assert int(s.ids[1]) in s.lists.as_dict(0)


def test_two_phase_evaluation_length_is_jittered_within_bounds():
    run = make("two-phase-medea", evaluation_steps=2000, evaluation_jitter=500)
    lengths = [run.strategy._evaluation_length() for _ in range(2000)]
    assert min(lengths) >= 1500 and max(lengths) <= 2000
    assert len(set(lengths)) > 300  # redrawn, not fixed


def test_original_medea_without_genomes_goes_inactive():
    run = make("medea", evaluation_steps=5)
    s = run.strategy
    for t in range(1, 5):
        step(run, t, [3], [0])  # only robot 0 hears anyone
    events = step(run, 5)
    assert events.births.robots.tolist() == [0]
    assert s.phase[0] == EVALUATING
    assert (s.phase[1:] == INACTIVE).all() and not s.active[1:].any()


def test_original_medea_parent_is_a_received_genome():
    run = make("medea", evaluation_steps=5)
    s = run.strategy
    sender_id = int(s.ids[3])
    for t in range(1, 5):
        step(run, t, [3], [0])
    events = step(run, 5)
    assert events.births.parents == ((sender_id,),)


@pytest.mark.parametrize("strategy", ["vanilla-ee", "two-phase-medea", "medea"])
def test_founders_are_reported_with_no_parents(strategy):
    scenario = testing.small_scenario()
    scenario["evolution"] = {"type": strategy}
    run = testing.build_run(scenario)
    assert run.genomes_born == run.n_robots
    assert len(set(run.strategy.ids.tolist())) == run.n_robots


def test_local_lists_keep_an_older_genome_of_the_same_sender():
    from swarmkit_plugins.medea import LocalLists

    lists = LocalLists(3, capacity=10)
    genomes = [np.zeros(2), np.ones(2), np.full(2, 2.0)]
    r, s = np.array([0, 0]), np.array([1, 1])  # robot 1 heard twice in one step
    lists.receive(r, s, np.array([11, 11]), np.array([1.0, 2.0]), genomes)
    (held,) = lists.as_dict(0).items()
    assert held[0] == 11 and held[1][0] == 2.0
    assert np.array_equal(held[1][1], genomes[1])
    newer = [genomes[0], np.full(2, 9.0), genomes[2]]
    lists.receive(np.array([0]), np.array([1]), np.array([12]), np.array([0.5]), newer)
    entries = lists.as_dict(0)
    assert set(entries) == {11, 12} and entries[11][0] == 2.0 and entries[12][0] == 0.5
    assert np.array_equal(entries[12][1], newer[1])
    assert np.array_equal(entries[11][1], genomes[1])
    lists.clear(0)
    assert lists.as_dict(0) == {}


def test_local_lists_capacity_replaces_the_least_fit():
    from swarmkit_plugins.medea import LocalLists

    lists = LocalLists(4, capacity=2)
    g = [np.zeros(1)] * 4
    lists.receive(
        np.array([0, 0]), np.array([1, 2]), np.array([1, 2]), np.array([5.0, 3.0]), g
    )
    lists.receive(np.array([0]), np.array([3]), np.array([3]), np.array([1.0]), g)
    assert set(lists.as_dict(0)) == {1, 2}  # less fit than all: rejected
    lists.receive(np.array([0]), np.array([3]), np.array([4]), np.array([3.0]), g)
    assert set(lists.as_dict(0)) == {1, 4}  # ties replace (>=, notes §1.1)


@given(st.floats(0, 1), st.integers(1, 200))
def test_tournament_size_rounds_as_asked_and_stays_in_range(pressure, n):
    from swarmkit_plugins.selection import tournament_size

    floor, ceil, nearest = (
        tournament_size(pressure, n, r) for r in ("floor", "ceil", "round")
    )
    assert floor == max(1, int(pressure * n))  # the thesis's, unchanged
    assert 1 <= floor <= nearest <= ceil <= n
    assert ceil - floor <= 1
    if pressure * n >= 1.5:
        assert nearest >= 2 and ceil >= 2


def test_every_selection_is_recorded_with_its_list_size(tmp_path):
    from swarmkit_plugins.selection import tournament_size

    data = testing.small_scenario(scenario__steps=1500, scenario__sample_every=100)
    data["evolution"]["selection"] = {"type": "tournament", "pressure": 0.5,
                                      "rounding": "ceil"}  # fmt: skip
    path = swarmkit.run(data, out=tmp_path)
    run = swarmkit.load(path)
    rows = run.plugin_data("medea")["datasets"]["selections"]
    step, robot, generation, size, entrants = rows.T
    births = len(run.phylogeny()) - run.n_robots  # every selection makes a child
    assert len(rows) == births > 0
    assert (size >= 1).all() and (np.diff(step) >= 0).all()
    assert all(
        e == tournament_size(0.5, s, "ceil")
        for s, e in zip(size, entrants, strict=True)
    )
    assert (generation >= 1).all() and set(robot) <= set(range(run.n_robots))
    samples = run.samples()
    measured = samples["selection_list_size"][~np.isnan(samples["selection_list_size"])]
    assert measured.size and (measured >= 1).all()
    from swarmkit_plugins.medea import EmbodiedEvolution

    m = EmbodiedEvolution.run_measures(run)
    assert m["list_size_at_selection"] == pytest.approx(size.mean())
    assert m["selections_two_or_more"] == pytest.approx(np.mean(entrants >= 2))


def test_the_selection_record_survives_a_resume(tmp_path):
    data = testing.small_scenario(scenario__steps=1500, scenario__sample_every=50)
    testing.check_resume(data, tmp_path)


def test_a_run_written_before_a_parameter_existed_is_the_same_run():
    from swarmkit.scenario import load_scenario, run_identity

    sc = load_scenario(testing.small_scenario())
    now = sc.to_toml()
    before = now.replace('rounding = "floor"\n', "")  # as written before it
    assert before != now
    assert run_identity(before) != run_identity(now)  # as text they differ
    assert run_identity(before, sc.registry) == run_identity(now, sc.registry)
