"""FAEA: histories, the p limits, aggregates, roulette, fixed-topology networks,
the regression task and its measures, distributed FAEA in mEDEA."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmkit import lineage as lin
from swarmkit import testing
from swarmkit.params import build_params
from swarmkit_plugins.aggregate import Max, Mean, RecencyParams, RecencyWeighted
from swarmkit_plugins.network import random_structure, relax
from swarmkit_plugins.regression import per_target_measures, period_measures, periods
from swarmkit_plugins.selection import Roulette, RouletteParams


def regression_scenario(p: float, steps: int = 6, **changes) -> dict:
    data = {
        "sensors": [],
        "actuators": [],
        "scenario": {"name": "faea", "seed": 2, "steps": steps, "sample_every": 1},
        "world": {"type": "rectangular-arena", "width": 200.0, "height": 200.0},
        "robot": {"type": "circular", "count": 12, "radius": 4.0},
        "controller": {
            "type": "fixed-topology-network",
            "add_nodes": 3,
            "add_connections": 4,
            "relaxation": 6,
        },
        "task": {"type": "regression", "samples": 20, "target_nodes": 2},
        "communication": {"type": "disc", "radius": 1.0},
        "evolution": {"type": "faea", "history_probability": p},
    }
    from swarmkit.scenario import set_dotted

    for key, value in changes.items():
        set_dotted(data, key.replace("__", "."), value, "test")
    return data


@pytest.fixture(scope="module")
def faea_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("faea") / "run.h5"
    return testing.run_small(regression_scenario(0.5), path)


def test_a_childs_history_is_its_parents_plus_the_parents_fitness(faea_run):
    graph = faea_run.phylogeny()
    children = [g for g in graph if graph.in_degree(g) == 1]
    assert len(children) == 12 * 6
    for child in children:
        (parent,) = graph.predecessors(child)
        pn, cn = graph.nodes[parent], graph.nodes[child]
        # one evaluation per individual: the fitness recorded at selection
        assert cn["parent_fitness"] == pytest.approx(pn["fitness"])
        assert lin.history(graph, child) == [
            *lin.history(graph, parent),
            pn["fitness"],
        ]
    deepest = max(children, key=lambda g: graph.nodes[g]["birth_step"])
    assert len(lin.history(graph, deepest)) == 6


def test_fitness_is_two_minus_the_error_on_the_current_target(faea_run):
    s = faea_run.samples()
    best = faea_run.robot_fitness.max(axis=1)
    np.testing.assert_allclose(best, 2 - s["best_error_1"])


def genomes_and_parents(run):
    graph = run.phylogeny()
    pairs = [
        (next(iter(graph.predecessors(g))), g) for g in graph if graph.in_degree(g)
    ]
    return [(run.genome(p), run.genome(c)) for p, c in pairs]


def test_p_one_copies_every_parent_and_p_zero_mutates_every_child(tmp_path):
    copied = testing.run_small(regression_scenario(1.0, steps=3), tmp_path / "a.h5")
    assert all(np.array_equal(p, c) for p, c in genomes_and_parents(copied))
    mutated = testing.run_small(regression_scenario(0.0, steps=3), tmp_path / "b.h5")
    assert not any(np.array_equal(p, c) for p, c in genomes_and_parents(mutated))


def test_p_one_selects_on_the_aggregated_history_not_the_current_fitness():
    run = testing.build_run(regression_scenario(1.0))
    strategy = run.strategy
    # give one individual an outstanding history and the worst current fitness
    strategy.histories = [np.array([0.0])] * 12
    strategy.histories[5] = np.array([100.0])
    rewards = np.linspace(1.0, 2.0, 12)
    rewards[5] = 0.0
    ids_before = strategy.ids.copy()
    events = strategy.step(1, rewards, np.zeros(0, int), np.zeros(0, int))
    parents = [p for (p,) in events.births.parents]
    assert sum(p == ids_before[5] for p in parents) >= 11  # 100 / (100 + 0) odds


histories = st.lists(
    st.lists(st.floats(-5, 5), min_size=0, max_size=12).map(np.array),
    min_size=1,
    max_size=8,
)


@given(histories)
def test_aggregates_of_histories(hs):
    rng = np.random.default_rng(0)
    mean = Mean(None, rng).aggregate(hs)
    best = Max(None, rng).aggregate(hs)
    flat = RecencyWeighted(RecencyParams(decay=1.0), rng).aggregate(hs)
    recent = RecencyWeighted(RecencyParams(decay=0.5), rng).aggregate(hs)
    for h, m, b, f, r in zip(hs, mean, best, flat, recent, strict=True):
        if len(h) == 0:
            assert math.isnan(m) and math.isnan(b) and math.isnan(r)
            continue
        assert m == pytest.approx(h.mean()) and f == pytest.approx(h.mean())
        assert b == h.max() and h.min() - 1e-9 <= r <= h.max() + 1e-9
        # the newest entry weighs at least half with decay 1/2
        assert abs(r - h[-1]) <= abs(h - h[-1]).max() / 2 + 1e-9


def test_recency_decay_is_validated():
    from swarmkit import ScenarioError

    with pytest.raises(ScenarioError, match="decay"):
        build_params(RecencyParams, {"decay": 0.0}, "agg", "t.toml", None)


def test_roulette_is_fitness_proportionate():  # conformance: test_conformance
    sel = Roulette(RouletteParams(), np.random.default_rng(4))
    picks = np.bincount(
        [sel.select(np.array([0.0, 1.0, 3.0, -2.0])) for _ in range(4000)]
    )
    assert len(picks) <= 3 and picks[0] == 0  # zero and negative never chosen
    assert picks[2] / picks[1] == pytest.approx(3.0, rel=0.15)
    uniform = np.bincount([sel.select(np.zeros(4)) for _ in range(4000)], minlength=4)
    assert uniform.min() > 850  # no positive entry: uniform


@settings(max_examples=60, deadline=None)
@given(
    fitness=st.lists(st.floats(-3, 3), min_size=1, max_size=12).map(np.array),
    exponent=st.floats(0.25, 4),
)
def test_roulette_transforms_weigh_by_rank_or_power(fitness, exponent):
    rng = np.random.default_rng(0)
    rank = Roulette(RouletteParams(transform="rank"), rng).weights(fitness)
    order = np.argsort(fitness, kind="stable")
    assert sorted(rank.tolist()) == pytest.approx(
        sorted(__import__("scipy").stats.rankdata(fitness).tolist())
    )
    assert np.all(np.diff(rank[order]) >= 0)  # better never weighs less
    assert rank.sum() == pytest.approx(len(fitness) * (len(fitness) + 1) / 2)
    power = Roulette(RouletteParams(transform="power", exponent=exponent), rng)
    np.testing.assert_allclose(
        power.weights(fitness), np.maximum(fitness, 0) ** exponent
    )
    pick = power.select(fitness)
    assert 0 <= pick < len(fitness)


def test_a_rank_roulette_prefers_the_best_in_proportion():
    sel = Roulette(RouletteParams(transform="rank"), np.random.default_rng(1))
    fitness = np.array([1.9, 1.2, 1.5])  # ranks 3, 1, 2
    picks = np.bincount([sel.select(fitness) for _ in range(6000)], minlength=3)
    np.testing.assert_allclose(picks / 6000, [3 / 6, 1 / 6, 2 / 6], atol=0.03)


def test_elitism_keeps_the_best_genome_unchanged():
    run = testing.build_run(regression_scenario(0.0, evolution__elite=2))
    strategy = run.strategy
    before = strategy.genomes.copy()
    rewards = np.linspace(1.0, 1.5, 12)
    rewards[7], rewards[3] = 1.9, 1.8  # the two best
    ids = strategy.ids.copy()
    events = strategy.step(1, rewards, np.zeros(0, int), np.zeros(0, int))
    parents = [p for (p,) in events.births.parents]
    assert parents[:2] == [ids[7], ids[3]]
    np.testing.assert_array_equal(strategy.genomes[0], before[7])
    np.testing.assert_array_equal(strategy.genomes[1], before[3])
    # with p = 0 every other child is mutated
    assert not any(np.array_equal(strategy.genomes[i], before[j])
                   for i in range(2, 12) for j in range(12))  # fmt: skip


@settings(max_examples=25, deadline=None)
@given(
    share=st.floats(0.05, 1.0),
    p=st.sampled_from([0.0, 0.5, 1.0]),
    seed=st.integers(0, 1000),
)
def test_truncation_never_selects_below_the_cut(share, p, seed):
    run = testing.build_run(regression_scenario(p, evolution__survival_fraction=share))
    strategy = run.strategy
    rewards = np.random.default_rng(seed).permutation(np.linspace(1.0, 2.0, 12))
    ids = strategy.ids.copy()
    events = strategy.step(1, rewards, np.zeros(0, int), np.zeros(0, int))
    keep = max(1, math.ceil(share * 12 - 1e-9))
    allowed = set(ids[np.argsort(-rewards)[:keep]].tolist())
    assert {p for (p,) in events.births.parents} <= allowed


def test_p_mutate_zero_clones_every_child(tmp_path):
    run = testing.run_small(
        regression_scenario(0.0, steps=3, evolution__p_mutate=0.0), tmp_path / "c.h5"
    )
    assert all(np.array_equal(p, c) for p, c in genomes_and_parents(run))
    half = testing.run_small(
        regression_scenario(0.0, steps=3, evolution__p_mutate=0.5), tmp_path / "d.h5"
    )
    same = [np.array_equal(p, c) for p, c in genomes_and_parents(half)]
    assert 0.2 < np.mean(same) < 0.8  # about half are exact clones


def test_the_default_options_are_alg_8_1():
    run = testing.build_run(regression_scenario(0.5))
    p = run.strategy.params
    assert (p.elite, p.survival_fraction, p.p_mutate) == (0, 1.0, 1.0)
    assert run.strategy.selection.params.transform == "none"


def reference_outputs(structure, weights, x, iterations):
    """A straightforward per-node synchronous evaluation, for comparison."""
    s = structure
    incoming = {k: [] for k in range(s.n_nodes)}
    for c, (a, b) in enumerate(zip(s.src.tolist(), s.dst.tolist(), strict=True)):
        incoming[b].append((a, weights[c]))
    state = [0.0] * s.n_nodes
    state[0] = 1.0
    for i, v in enumerate(x):
        state[1 + i] = v
    for _ in range(iterations):
        new = list(state)
        for k in range(s.first_free, s.n_nodes):
            new[k] = math.tanh(sum(w * state[a] for a, w in incoming[k]))
        state = new
    return [state[o] for o in s.outputs]


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n_in=st.integers(1, 3),
    n_out=st.integers(1, 2),
    nodes=st.integers(0, 6),
    links=st.integers(0, 10),
    recurrent=st.floats(0, 1),
)
def test_the_compiled_network_matches_a_per_node_evaluation(
    seed, n_in, n_out, nodes, links, recurrent
):
    rng = np.random.default_rng(seed)
    s, w = random_structure(rng, n_in, n_out, nodes, links, recurrent)
    assert s.n_hidden == nodes
    pairs = list(zip(s.src.tolist(), s.dst.tolist(), strict=True))
    assert len(set(pairs)) == len(pairs)  # no duplicate connection
    assert min(s.dst) >= s.first_free  # nothing feeds the bias or the inputs
    assert len(pairs) <= (1 + n_in) * n_out + nodes + links
    weights = rng.uniform(-2, 2, (3, len(pairs)))
    x = rng.uniform(-1, 1, (3, 4, n_in))
    got = relax(weights, s.src, s.dst, s.n_nodes, s.first_free, x, 5, s.outputs)
    for r in range(3):
        for k in range(4):
            want = reference_outputs(s, weights[r], x[r, k], 5)
            np.testing.assert_allclose(got[r, k], want, atol=1e-12)


def test_forward_steps_relax_the_same_network():
    run = testing.build_run(regression_scenario(0.5))
    controller = run.controller
    x = np.full((12, 1), 0.3)
    evaluated = controller.evaluate(np.full((12, 1, 1), 0.3))[:, 0, :]
    controller.state[:] = 0.0
    for _ in range(6):  # relaxation = 6
        out = controller.forward(x)
    np.testing.assert_allclose(out, evaluated)


def test_period_measures_on_a_hand_built_run():
    target = np.array([1] * 4 + [2] * 4 + [1] * 4)
    best_1 = np.array([0.3, 0.1, 0.04, 0.02, 0.5, 0.6, 0.7, 0.8, 0.2, 0.03, 0.01, 0.0])
    best_2 = np.array([0.9] * 4 + [0.2, 0.2, 0.2, 0.2] + [0.4] * 4)
    assert periods(target) == [(0, 4), (4, 8), (8, 12)]
    m = period_measures(target, best_1, best_2, 0.05)
    assert m["gens_to_threshold_p1"] == 3  # 0.04 at the third generation
    assert m["gens_to_threshold_p2"] == 4  # never reached: the period's length
    assert m["gens_to_threshold_p3"] == 2
    assert m["start_error_p3"] == 0.2
    assert m["returning_gens_to_threshold"] == 2 and m["returning_start_error"] == 0.2
    # while target 2 is trained, target 1's error; then target 2's
    assert m["untrained_target_error"] == pytest.approx(
        np.mean([0.5, 0.6, 0.7, 0.8, 0.4, 0.4, 0.4, 0.4])
    )


def test_per_target_measures_compare_each_targets_first_and_returning_periods():
    # t1, t2, t1, t2 of three generations each
    target = np.array([1] * 3 + [2] * 3 + [1] * 3 + [2] * 3)
    best = np.array(
        [
            [0.3, 0.2, 0.04] + [0.5] * 3 + [0.04, 0.01, 0.0] + [0.6] * 3,
            [0.9] * 3 + [0.3, 0.3, 0.3] + [0.7] * 3 + [0.2, 0.1, 0.03],
        ]
    )
    m = per_target_measures(target, best, 0.05)
    assert m["first_gens_to_threshold_t1"] == 3
    assert m["returning_gens_to_threshold_t1"] == 1
    assert m["readaptation_gain_t1"] == 2  # re-learnt two generations sooner
    assert m["first_gens_to_threshold_t2"] == 3  # never: the period's length
    assert m["returning_gens_to_threshold_t2"] == 3
    assert m["readaptation_gain_t2"] == 0
    assert m["returning_start_error_t1"] == 0.04
    assert m["trained_error_t2"] == pytest.approx(np.mean([0.3] * 3 + [0.2, 0.1, 0.03]))
    # the same from period_measures, beside the cross-target measures
    both = period_measures(target, best[0], best[1], 0.05)
    assert both["readaptation_gain_t1"] == 2 and "untrained_target_error" in both


def test_a_task_that_drives_the_controller_refuses_sensors(tmp_path):
    import swarmkit
    from swarmkit import RunFailed

    data = regression_scenario(0.5)
    data["sensors"] = [{"type": "obstacle-rays"}]
    with pytest.raises(RunFailed, match="no sensors and no actuators"):
        swarmkit.run(data, out=tmp_path)


def medea_faea(p: float) -> dict:
    return testing.small_scenario(evolution__history_probability=p, scenario__steps=600)


def test_distributed_faea_copies_on_history_and_extends_histories(tmp_path):
    run = testing.run_small(medea_faea(1.0), tmp_path / "a.h5")
    graph = run.phylogeny()
    children = [g for g in graph if graph.in_degree(g)]
    assert len(children) >= 16
    for child in children:
        (parent,) = graph.predecessors(child)
        assert np.array_equal(run.genome(parent), run.genome(child))
        assert lin.history(graph, child)[-1] == graph.nodes[child]["parent_fitness"]
    plain = testing.run_small(medea_faea(0.0), tmp_path / "b.h5")
    pairs = genomes_and_parents(plain)
    assert pairs and not any(np.array_equal(p, c) for p, c in pairs)


def test_distributed_faea_parent_fitness_is_the_selected_entrys():
    run = testing.build_run(medea_faea(0.5))
    strategy = run.strategy
    rng = np.random.default_rng(0)
    last = {}
    births = 0
    none = np.zeros(0, int)
    for t in range(1, 600):
        events = strategy.step(t, rng.integers(0, 3, 8).astype(float), none, none)
        if events.evaluations is not None:
            e = events.evaluations
            last.update(zip(e.robots.tolist(), e.fitness.tolist(), strict=True))
        if events.births is not None:
            # no communication: each list holds only the robot's own genome
            b = events.births
            want = [last[r] for r in b.robots.tolist()]
            np.testing.assert_array_equal(b.parent_fitness, want)
            births += len(b.robots)
    assert births >= 16


def test_phylogeny_lineage_prints_the_faea_history(faea_run):
    from click.testing import CliRunner

    from swarmkit.cli import main

    graph = faea_run.phylogeny()
    last = max(graph, key=lambda g: graph.nodes[g]["birth_step"])
    result = CliRunner().invoke(
        main, ["phylogeny", str(faea_run.path), "--lineage", str(last)]
    )
    assert result.exit_code == 0, result.output
    hist = lin.history(graph, last)
    assert "parent fitness" in result.output
    assert f"history: {len(hist)} entries, mean {np.mean(hist):.4g}" in result.output
    rows = [
        line.split()
        for line in result.output.splitlines()
        if line[:8].strip().isdigit()
    ]
    assert [float(r[-1]) for r in rows[:-1]] == pytest.approx(hist[::-1], rel=1e-3)


def test_founders_weights_may_be_positive_like_the_codes():
    sym = testing.build_run(regression_scenario(0.5)).strategy.genomes
    pos = testing.build_run(
        regression_scenario(0.5, controller__init_interval="positive")
    ).strategy.genomes
    assert sym.min() < -0.5 and sym.max() > 0.5
    assert (
        pos.min() >= 0.0
        and pos.max() < 1.0
        and pos.mean() == pytest.approx(0.5, abs=0.1)
    )


class FakeRun:
    """What Regression.run_measures reads from a run."""

    def __init__(self, target, best_1, best_2):
        self._s = {"target": target, "best_error_1": best_1, "best_error_2": best_2}
        self.scenario = {"task": {"threshold": 0.05}}

    def samples(self):
        return self._s


def test_the_within_condition_test_pairs_each_runs_first_and_returning_periods():
    from swarmkit_plugins.regression import Regression

    target = np.array([1] * 4 + [2] * 4 + [1] * 4 + [2] * 4)
    runs = []
    for k in range(8):  # target 1: reached at generation 4 first, 1 + k % 2 after
        back = [0.3] * (k % 2) + [0.04] + [0.3] * (3 - k % 2)
        e1 = np.r_[[0.3, 0.2, 0.1, 0.04], [0.5] * 4, back, [0.5] * 4]
        e2 = np.r_[[0.9] * 4, [0.3, 0.04, 0.01, 0.0], [0.7] * 4, [0.3, 0.04, 0.01, 0.0]]
        runs.append(FakeRun(target, e1, e2))
    m = Regression.condition_measures(runs)
    assert m["readaptation_gain_t1_median"] == 2.5  # 4 - 1 and 4 - 2, half each
    assert m["readaptation_gain_t1_wilcoxon_p"] < 0.01  # every run re-learns faster
    assert m["readaptation_gain_t2_median"] == 0  # the same speed each time
    assert m["readaptation_gain_t2_wilcoxon_p"] == 1.0
