"""odNEAT: the batched phenotype, energy and fitness, tabu and population rules,
species, and whole runs with each marker."""

from __future__ import annotations

import math
from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_neat import evolve

from swarmkit import testing
from swarmkit.scenario import set_dotted
from swarmkit_plugins import neat, odneat_populations
from swarmkit_plugins.odneat import PRESETS, STEEPNESS


def odneat_scenario(**changes) -> dict:
    data = {
        "scenario": {"name": "od", "seed": 3, "steps": 600, "sample_every": 100},
        "world": {"type": "rectangular-arena", "width": 200.0, "height": 200.0},
        "robot": {"type": "circular", "count": 12, "radius": 5.0, "ray_range": 30.0},
        "sensors": [
            {"type": "obstacle-rays", "encoding": "distance"},
            {"type": "energy"},
        ],
        "actuators": [{"type": "differential-drive", "max_speed": 2.0}],
        "controller": {"type": "neat-network"},
        "task": {"type": "energy-navigation"},
        "evolution": {"type": "odneat", "preset": "odNForTune"},
    }
    for key, value in changes.items():
        set_dotted(data, key.replace("__", "."), value, "test")
    return data


def reference_forward(genome, inputs, cycles):
    """Per-node synchronous updates with NEAT's steepened sigmoid."""
    kinds = dict(zip(genome.node_key.tolist(), genome.node_kind.tolist(), strict=True))
    state = dict.fromkeys(kinds, 0.0)
    inputs_keys = [k for k in genome.node_key.tolist() if kinds[k] == neat.INPUT]
    outputs = [k for k in genome.node_key.tolist() if kinds[k] == neat.OUTPUT]
    for _ in range(cycles):
        for k in kinds:
            if kinds[k] == neat.BIAS:
                state[k] = 1.0
        for k, v in zip(inputs_keys, inputs, strict=True):
            state[k] = v
        total = dict.fromkeys(kinds, 0.0)
        g = genome
        links = zip(g.src, g.dst, g.weight, g.enabled, strict=True)
        for s, d, w, e in links:
            if e:
                total[d] += w * state[s]
        state = {
            k: (
                1 / (1 + math.exp(-STEEPNESS * total[k]))
                if kinds[k] >= neat.OUTPUT
                else state[k]
            )
            for k in kinds
        }
    return [2 * state[k] - 1 for k in outputs]


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 10**6), st.integers(0, 30)), min_size=3, max_size=3
    )
)
def test_dense_compilation_matches_a_per_node_evaluation(specs):
    run = testing.build_run(
        odneat_scenario(robot__count=3, sensors=[{"type": "energy"}] * 3)
    )
    controller = run.controller  # 3 inputs, 2 outputs, as test_neat's genomes
    genomes = [evolve(seed, steps) for seed, steps in specs]
    controller.load(np.arange(3), genomes)
    x = np.array([[0.3, -0.2, 0.9], [0.0, 1.0, -1.0], [0.5, 0.5, 0.5]])
    for _ in range(4):
        out = controller.forward(x)
    for r, g in enumerate(genomes):
        np.testing.assert_allclose(out[r], reference_forward(g, x[r], 4), atol=1e-12)


def test_the_fused_pass_follows_matrices_that_grew():
    """A genome that outgrows the matrices replaces them (kernel_epoch is
    raised); the next control step runs on the new ones, as the batch does."""
    data = odneat_scenario(robot__count=3, sensors=[{"type": "energy"}] * 3)
    run = testing.build_run(data)
    control, c = run._control, run.controller
    assert len(control.passes) == 1  # sensors, network and drive: one pass
    big = evolve(5, 400)
    assert 1 + 3 + 2 + big.n_hidden > c.weights.shape[1]  # it must grow
    epoch = c.kernel_epoch
    c.load(np.array([1]), [big])
    assert c.kernel_epoch > epoch
    fused = control.run()[1].copy()
    x = control.inputs[1]
    np.testing.assert_allclose(fused, reference_forward(big, x, 1), atol=1e-12)


def test_loading_one_robot_leaves_the_others_alone():
    run = testing.build_run(
        odneat_scenario(robot__count=3, sensors=[{"type": "energy"}] * 3)
    )
    c = run.controller
    c.forward(np.ones((3, 3)))
    w0, s0 = c.weights[0].copy(), c.state[0].copy()
    big = evolve(5, 120)  # may outgrow the matrices
    c.load(np.array([1]), [big])
    k = w0.shape[0]
    np.testing.assert_array_equal(c.weights[0][:k, :k], w0)
    np.testing.assert_array_equal(c.state[0][:k], s0)
    assert c.weights.shape[1] >= 1 + 3 + 2 + big.n_hidden
    assert not c.state[1].any()  # a new controller starts from rest


def test_navigation_energy_on_hand_values():
    run = testing.build_run(odneat_scenario())
    w = run.world
    w.sense()
    w.command_speed[:] = w.max_speed  # v_t = 1, v_r = 0: straight at full speed
    w.command_turn[:] = 0.0
    w.ray_first_dist[:] = w.ray_range  # nothing in sight
    delta = run.task.step(w, np.ones(12, bool))
    np.testing.assert_allclose(delta, 2 * 2 * (1 / 3 + 0.5) - 1)
    w.ray_first_dist[:, 3] = w.ray_range / 4  # an obstacle at a quarter of the range
    w.command_turn[:] = w.max_turn  # v_r = 1: v_R = 1/3, v_L = 1
    right, left = 1 / 3, 1.0
    speed = abs(right / 2 + 0.5) + abs(left / 2 + 0.5)
    want = 2 * speed * (1 - math.sqrt(abs(right - left))) * 0.25 - 1
    np.testing.assert_allclose(run.task.step(w, np.ones(12, bool)), want)
    active = np.arange(12) != 5  # a robot not being evaluated gains nothing
    w.ray_first_dist[7] = w.ray_range  # and each robot sees its own rays
    delta = run.task.step(w, active)
    assert delta[5] == 0.0 and delta[4] == pytest.approx(want)
    assert delta[7] == pytest.approx(2 * speed * (1 - math.sqrt(2 / 3)) - 1)


def step(strategy, t, rewards):
    none = np.zeros(0, int)
    return strategy.step(t, np.asarray(rewards, float), none, none)


def test_energy_is_clamped_fitness_is_a_running_mean_and_maturation_protects():
    run = testing.build_run(odneat_scenario())
    s = run.strategy
    p = s.params
    assert (p.maturation, p.population_size) == (5, 6)  # odNForTune
    step(s, 1, np.full(12, 500.0))
    assert np.all(s.energy == 200.0)  # clamped at e_max
    for t in range(2, 31):
        step(s, t, np.full(12, -3.0))
    assert np.all(s.energy == 200.0 - 3 * 29)
    step(s, 31, np.full(12, -1000.0))
    assert np.all(s.energy == 100.0)  # clamped at 0, then replaced: e_init
    # f: mean of e_init and the energies sampled every 10 cycles
    run2 = testing.build_run(odneat_scenario())
    s2 = run2.strategy
    samples = [100.0]
    for t in range(1, 31):
        step(s2, t, np.full(12, 1.0))
        if t % 10 == 0:
            samples.append(s2.energy[0])
    assert s2.fitness[0] == pytest.approx(np.mean(samples))
    # at zero energy inside the maturation period nobody is replaced
    run3 = testing.build_run(odneat_scenario())
    s3 = run3.strategy
    assert step(s3, 3, np.full(12, -1000.0)).births is None
    events = step(s3, 6, np.zeros(12))
    assert events.births is not None and len(events.births.ids) == 12


def test_end_of_life_keeps_the_old_genome_and_starts_the_child_fresh():
    run = testing.build_run(odneat_scenario())
    s = run.strategy
    old = int(s.ids[0])
    rewards = np.zeros(12)
    rewards[0] = -1000.0
    events = step(s, 10, rewards)
    (child,) = events.births.ids.tolist()
    assert events.evaluations.genome_ids.tolist() == [old]
    pops = s.populations
    assert int(s.ids[0]) == child and s.energy[0] == 100.0 and s.fitness[0] == 100.0
    assert old in pops.population(0) and child in pops.population(0)
    assert [g for g, _ in pops.tabu(0)] == [old]
    assert events.births.parents == ((old,),)  # alone: its own genome is the parent
    decoded = neat.decode(events.births.genomes[0])
    np.testing.assert_array_equal(decoded.link_key, s.store[child].link_key)


def test_tabu_rejects_similar_genomes_and_forgets_after_its_timeout():
    run = testing.build_run(odneat_scenario(evolution__tabu_timeout=3))
    s = run.strategy
    a, b = int(s.ids[0]), int(s.ids[1])
    s._to_tabu(0, a)
    assert not s._tabu_approves(0, a)  # distance 0 < 1: rejected, timeout reset
    assert s.populations.tabu(0) == [[a, 3]]
    far = int(s.run.new_genome_ids(1)[0])
    g = s.store[a]
    s.store[far] = g.with_links(weight=g.weight + 50.0)  # W far above the threshold
    for expected in (2, 1):
        assert s._tabu_approves(0, far)
        assert s.populations.tabu(0) == [[a, expected]]
    assert s._tabu_approves(0, far) and s.populations.tabu(0) == []  # expired
    assert b != a


def test_a_full_population_takes_a_fitter_newcomer_and_evicts_the_worst():
    run = testing.build_run(odneat_scenario(evolution__population_size=2))
    s = run.strategy
    r, active = 0, int(s.ids[0])
    x, y = int(s.ids[1]), int(s.ids[2])
    s._insert(r, x, 50.0)
    assert list(s.populations.population(r)) == [active, x]
    assert not s._accepts(r, 40.0) and s._accepts(r, 60.0)
    s._insert(r, y, 60.0)
    assert list(s.populations.population(r)) == [active, y]
    assert [g for g, _ in s.populations.tabu(r)] == [x]
    s._insert(r, y, 80.0)  # heard again: running mean of the received energies
    assert s.populations.population(r)[y][0] == pytest.approx(70.0)


def test_species_fitness_and_broadcast_probability():
    run = testing.build_run(odneat_scenario(evolution__population_size=4))
    s = run.strategy
    r, active = 0, int(s.ids[0])
    twin = int(s.run.new_genome_ids(1)[0])
    far = int(s.run.new_genome_ids(1)[0])
    g = s.store[active]
    s.store[twin] = g
    s.store[far] = g.with_links(weight=g.weight + 50.0)
    s._insert(r, twin, 50.0)
    s._insert(r, far, 80.0)
    assert s.populations.species_of(r) == [[active, twin], [far]]
    f = s.species_fitness(r)
    np.testing.assert_allclose(f, [(100 + 50) / 2 / 2, 80.0])  # mean / |S|
    assert s._broadcast_probability(r) == pytest.approx(f[0] / f.sum())


@pytest.mark.parametrize("marker", ["gene-clocks", "timestamps", "drifting-timestamps"])
def test_whole_runs_store_decodable_networks(marker, tmp_path):
    data = odneat_scenario(
        evolution__marker__type=marker, evolution__preset="odNNavTune"
    )
    run = testing.run_small(data, tmp_path / "run.h5")
    s = run.samples()
    assert {"swarm_fitness", "species_per_robot", "controller_size"} <= set(s)
    np.testing.assert_array_equal(run.swarm_fitness, s["swarm_fitness"])
    genes: dict[int, set] = {}
    for gid in run._lineage["genome"].tolist():
        g = neat.decode(run.genome(gid))
        for k, a, b in zip(
            g.link_key.tolist(), g.src.tolist(), g.dst.tolist(), strict=True
        ):
            genes.setdefault(k, set()).add((a, b))
    assert len(genes) > neat.n_initial_links(9, 2)  # structure was added
    if marker != "drifting-timestamps":  # a marker always names one connection
        assert all(len(v) == 1 for v in genes.values())
        assert not s["marker_conflicts"].any()


def test_presets_fill_only_what_the_scenario_leaves_open():
    from swarmkit.scenario import load_scenario

    sc = load_scenario(
        odneat_scenario(evolution__preset="gcNavTune", evolution__p_mate=0.5)
    )
    p = sc.setup.evolution.params
    assert p.p_mate == 0.5 and p.p_mutate == PRESETS["gcNavTune"]["p_mutate"]
    again = load_scenario(__import__("tomllib").loads(sc.to_toml()))
    assert again.setup.evolution.params == p


def test_network_command_draws_and_exports_a_genome(tmp_path):
    import networkx as nx
    from click.testing import CliRunner

    from swarmkit.cli import main

    run = testing.run_small(
        odneat_scenario(evolution__preset="odNNavTune"), tmp_path / "r.h5"
    )
    gid = int(run.final_genome_ids[0])
    invoke = CliRunner().invoke
    out = invoke(
        main, ["network", str(run.path), str(gid), "-o", str(tmp_path / "g.graphml")]
    )
    assert out.exit_code == 0, out.output
    graph = nx.read_graphml(tmp_path / "g.graphml")
    genome = neat.decode(run.genome(gid))
    assert graph.number_of_edges() == len(genome.link_key)
    assert graph.number_of_nodes() == len(genome.node_key)
    out = invoke(
        main, ["network", str(run.path), str(gid), "-o", str(tmp_path / "g.png")]
    )
    assert out.exit_code == 0 and (tmp_path / "g.png").stat().st_size > 1000
    out = invoke(main, ["network", str(run.path), "99999999"])
    assert out.exit_code == 1 and "no genome with id 99999999" in out.output
    # the default perceptron draws too: every input (sensor columns, bias,
    # previous outputs) linked to every output, labelled from the sensors
    plain = testing.run_small(testing.small_scenario(), tmp_path / "p.h5")
    out = invoke(
        main, ["network", str(plain.path), "0", "-o", str(tmp_path / "p.graphml")]
    )
    assert out.exit_code == 0, out.output
    assert "0 hidden neurons, 38 enabled links (38 genes)" in out.output
    g = nx.read_graphml(tmp_path / "p.graphml")
    labels = nx.get_node_attributes(g, "label")
    assert "obstacle-rays 0" in labels.values() and "bias" in labels.values()
    weights = [d["weight"] for *_, d in g.edges(data=True)]
    assert sorted(weights) == sorted(plain.genome(0).tolist())
    assert "Traceback" not in out.output


@pytest.mark.parametrize("solid", [True, False])
def test_items_block_robots_only_when_solid(solid):
    data = odneat_scenario(
        task={"type": "energy-collection"},
        world__items={"count": 1, "radius": 6.0, "footprint": 10.0, "solid": solid},
    )
    run = testing.build_run(data)
    w = run.world
    w.pos[:] = [[20.0 + 12 * i, 180.0] for i in range(12)]  # out of the way
    w.pos[0] = w.item_pos[0] - [20.0, 0.0]
    w.heading[0] = 0.0
    w.command_speed[:] = 0.0
    w.command_speed[0] = 2.0
    w.command_turn[:] = 0.0
    reached = False
    for _ in range(15):
        w.sense()
        w.move(np.ones(12, bool))
        reached |= w.on_item[0] == 0
    gap = np.linalg.norm(w.pos[0] - w.item_pos[0])
    if solid:  # stopped at the disc: radius 5 + 6, outside the 10 px footprint
        assert not reached and gap >= 11.0 - 1e-9
    else:  # drove over the item, through its footprint
        assert reached and w.pos[0, 0] > w.item_pos[0, 0]


def test_a_marker_experiment_reports_on_the_sampled_swarm_fitness(tmp_path):
    from swarmkit.experiment import run_experiment
    from swarmkit.report import write_report
    from swarmkit.scenario import load_scenario

    data = odneat_scenario(scenario__sample_every=50, scenario__replicates=2)
    data["sweep"] = {"evolution.marker.type": ["gene-clocks", "timestamps"]}
    result = run_experiment(load_scenario(data), out=tmp_path / "exp")
    assert result.failed == 0
    text, folder = write_report(tmp_path / "exp", target_frac=0.8, full=True)
    assert "samples 12 (swarm fitness sampled by the strategy)" in text
    assert "f_c    type=gene-clocks vs type=timestamps" in text
    assert (folder / "samples.png").exists() and (folder / "swarm_fitness.png").exists()


def test_best_genome_of_an_odneat_run_is_the_best_latest_evaluation(tmp_path):
    from click.testing import CliRunner

    from swarmkit.cli import main

    run = testing.run_small(
        odneat_scenario(evolution__preset="odNNavTune"), tmp_path / "r.h5"
    )
    e = run._eval
    latest = {r: i for i, r in enumerate(e["robot"].tolist())}
    rows = list(latest.values())
    best = int(e["genome"][rows[int(np.argmax(e["fitness"][rows]))]])
    out = CliRunner().invoke(main, ["phylogeny", str(run.path), "--best"])
    assert out.exit_code == 0, out.output
    assert out.output.startswith(f"ancestry of genome {best} ")


def test_coarse_unsynchronised_clocks_show_up_as_marker_conflicts():
    data = odneat_scenario(
        evolution__marker={
            "type": "drifting-timestamps",
            "offset_sd": 0.0,
            "drift_sd": 0.0,
            "ticks_per_cycle": 0.001,  # every innovation of the run in one tick
        }
    )
    run = testing.build_run(data)
    s = run.strategy
    rng = np.random.default_rng(1)
    grown = {}
    for r in range(12):  # each robot adds one random link at the same cycle
        g = s.store[int(s.ids[r])]
        new = neat.add_link(g, rng, 1.0, lambda r=r: s.marker.new_link(r, 7))
        if new is not None:
            grown[r] = new
            s.store[int(s.ids[r])] = new
    pairs = {(int(g.src[-1]), int(g.dst[-1])) for g in grown.values()}
    keys = {int(g.link_key.max()) for g in grown.values()}
    assert len(keys) == 1  # one marker for every robot's innovation
    assert s.sample()["marker_conflicts"] == (1.0 if len(pairs) > 1 else 0.0)
    assert len(pairs) > 1


def _population_ops():
    robots = st.integers(0, 11)
    energies = st.lists(st.floats(0.0, 200.0), min_size=12, max_size=12)
    pairs = st.lists(st.tuples(robots, robots).filter(lambda p: p[0] != p[1]),
                     max_size=30)  # fmt: skip
    deliver = st.tuples(st.just("deliver"), pairs, energies)
    birth = st.tuples(st.just("birth"), st.sets(robots, min_size=1), energies)
    fitness = st.tuples(st.just("fitness"), st.just(()), energies)
    return st.lists(st.one_of(deliver, deliver, birth, fitness), min_size=1,
                    max_size=40)  # fmt: skip


@settings(max_examples=40, deadline=None)
@given(
    ops=_population_ops(),
    size=st.sampled_from([1, 2, 3, 9]),
    shared=st.sampled_from(["shared", "mean"]),
    heard=st.sampled_from(["mean", "latest"]),
    term=st.sampled_from(["sum", "mean"]),
)
def test_population_arrays_match_the_per_robot_objects(ops, size, shared, heard, term):
    """Receptions and births through the strategy's own methods leave every
    robot with the population, species, tabu list and broadcast probability
    of the former per-robot Python objects (tests/odneat_objects.py),
    including many births at once (tabu rows growing past their first
    capacity) and populations of one."""
    from odneat_objects import ObjectPopulations

    data = odneat_scenario(
        evolution__population_size=size, evolution__species_fitness=shared,
        evolution__received_fitness=heard, evolution__weight_term=term,
        evolution__c_weight=0.05 if term == "sum" else 1.0,
        evolution__compatibility=1.0, evolution__tabu_threshold=0.8,
        evolution__tabu_timeout=25,
    )  # fmt: skip
    with mock.patch.object(odneat_populations, "_TABU_START", 1):  # rows grow
        s = testing.build_run(data).strategy
    oracle = ObjectPopulations(s.ids, 100.0, s.params, s.store)
    for step, (kind, arg, energy) in enumerate(ops, start=10):
        s.energy[:] = energy
        if kind == "deliver" and arg:
            senders = np.array([a for a, _ in arg], np.int64)
            receivers = np.array([b for _, b in arg], np.int64)
            s._deliver(senders, receivers)
            oracle.deliver(senders.tolist(), receivers.tolist(), s.energy.tolist())
        elif kind == "birth":
            events = s._replace(step, np.array(sorted(arg), np.int64))
            for r, child in zip(sorted(arg), events.births.ids.tolist(), strict=True):
                oracle.birth(r, child)
        elif kind == "fitness":
            s._sample_fitness()
            oracle.set_active_fitness(s.fitness)
        for r in range(12):
            assert s.populations.population(r) == oracle.population[r]
            assert s.populations.species_of(r) == oracle.species[r]
            assert s.populations.tabu(r) == oracle.tabu[r]
            assert s.broadcast_p[r] == oracle.broadcast_probability(r)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), max_size=300))
def test_species_totals_sum_in_numpy_order(values):
    """The broadcast probability's total is np.sum's pairwise sum, bit for
    bit, at every length (blocks of 8, halves past 128)."""
    a = np.array(values + [7.0], float)  # a tail the sum must not read
    assert odneat_populations._numpy_sum(a, len(values)) == a[: len(values)].sum()


def test_a_checkpoint_of_the_per_robot_layout_resumes_into_arrays():
    """Checkpoints written before the arrays saved each robot's population,
    species and tabu list as lists; restoring one gives the same arrays."""
    run = testing.build_run(odneat_scenario(evolution__tabu_timeout=40))
    s = run.strategy
    for step in range(10, 400, 10):  # births and receptions fill P and tabu
        rewards = np.where(np.arange(12) % 3 == step % 3, -1000.0, 0.0)
        s.step(step, rewards, np.arange(12), (np.arange(12) + 1) % 12)
    state = s.checkpoint_state()
    pops = state.pop("populations")
    state["robots"] = [
        {"population": s.populations.population(r), "species":
         s.populations.species_of(r), "tabu": s.populations.tabu(r)}
        for r in range(12)
    ]  # fmt: skip
    assert max(len(r["tabu"]) for r in state["robots"]) > 0
    fresh = testing.build_run(odneat_scenario(evolution__tabu_timeout=40)).strategy
    fresh.restore_state(state)
    for r in range(12):
        assert fresh.populations.population(r) == s.populations.population(r)
        assert fresh.populations.species_of(r) == s.populations.species_of(r)
        assert fresh.populations.tabu(r) == s.populations.tabu(r)
    np.testing.assert_array_equal(fresh.populations.n_species, pops["n_species"])
    assert fresh.distance(int(s.ids[0]), int(s.ids[1])) == s.distance(
        int(s.ids[0]), int(s.ids[1])
    )


def test_cached_distances_stay_true_when_an_id_gets_another_genome():
    s = testing.build_run(odneat_scenario()).strategy
    p, ids = s.params, s.ids.tolist()

    def exact(a, b):
        return neat.distance(s.store[a], s.store[b], p.c_excess, p.c_disjoint,
                             p.c_weight, p.weight_term)  # fmt: skip

    for _ in range(2):  # computed, then from the cache
        assert all(s.distance(a, b) == exact(a, b) for a in ids for b in ids)
    g = s.store[ids[1]]
    s.store[ids[1]] = g.with_links(weight=g.weight + 3.0)
    assert s.distance(ids[0], ids[1]) == exact(ids[0], ids[1])


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 40)), min_size=1,
                max_size=8))  # fmt: skip
def test_swarm_measures_match_each_genome(specs):
    """controller_size, hidden_neurons and marker_conflicts of the swarm,
    computed for all running genomes at once, equal the per-genome values."""
    from swarmkit_plugins.odneat import _marker_conflicts, _sizes

    genomes = [evolve(seed, steps) for seed, steps in specs]
    for i in range(1, len(genomes)):  # markers shared across genomes, on purpose
        keys = genomes[i].link_key.copy()
        keys[:i] = genomes[i - 1].link_key[-i:]
        genomes[i] = genomes[i].with_links(link_key=keys)
    sizes, hidden = _sizes(genomes)
    assert sizes.tolist() == [g.size for g in genomes]
    assert hidden.tolist() == [g.n_hidden for g in genomes]
    named: dict[int, set] = {}
    for g in genomes:
        for k, a, b in zip(g.link_key.tolist(), g.src.tolist(), g.dst.tolist(),
                           strict=True):  # fmt: skip
            named.setdefault(k, set()).add((a, b))
    assert _marker_conflicts(genomes) == sum(len(v) > 1 for v in named.values())


def _python_parents(rng, population, species, fitness_of_species):
    """The parent choice as odNEAT's Python did it: `rng.choice` for the
    species (by F(S)) and for each binary tournament's pair."""
    f = fitness_of_species
    if f.sum() > 0:
        k = int(rng.choice(len(f), p=f / f.sum()))
    else:
        k = int(rng.integers(len(species)))

    def tournament(members):
        if len(members) == 1:
            return members[0]
        i, j = rng.choice(len(members), 2, replace=False)
        a, b = members[int(i)], members[int(j)]
        return a if population[a][0] >= population[b][0] else b

    return tournament(species[k]), tournament(species[k])


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 6), st.floats(0.0, 300.0) | st.just(0.0)),
        min_size=1,
        max_size=7,
    ),
    st.booleans(),
    st.integers(0, 2**63 - 1),
)
def test_the_compiled_parent_choice_draws_as_numpy_choice(members, shared, seed):
    """`pick_parents` picks the parents `rng.choice` would (species roulette,
    two binary tournaments), with their fitness, and leaves the generator
    in the same state."""
    from swarmkit import draws

    settings_ = (0.5, 1.5, 0.4, False, 3.0, 1.0, 50, shared, False, 7)
    pops = odneat_populations.LocalPopulations(1, 7, settings_)
    founded: dict[int, int] = {}  # species numbered in the order founded
    for i, (label, fitness) in enumerate(members):
        pops.gid[0, i], pops.fitness[0, i], pops.heard[0, i] = 100 + i, fitness, 1
        pops.species[0, i] = founded.setdefault(label, len(founded))
    pops.size[0], pops.n_species[0] = len(members), len(founded)
    mine, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
    got = odneat_populations.pick_parents(
        draws.source(mine), pops.arrays(), settings_, 0
    )
    f = np.empty(7)
    k = odneat_populations.species_fitness(pops.arrays(), settings_, 0, f)
    population = pops.population(0)
    p1, p2 = _python_parents(theirs, population, pops.species_of(0), f[:k])
    assert got == (p1, p2, population[p1][0], population[p2][0])
    assert mine.bit_generator.state == theirs.bit_generator.state


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-300, 300) | st.just(-0.0),
            st.floats(-300, 300),
            st.integers(0, 40),
        ),
        min_size=1,
        max_size=20,
    ),  # fmt: skip
    st.integers(0, 60),
)
def test_energy_is_clipped_as_numpy_clips_and_deaths_are_counted(rows, step):
    from swarmkit_plugins.odneat import _spend

    energy = np.array([e for e, _, _ in rows])
    rewards = np.array([r for _, r, _ in rows])
    birth = np.array([b for _, _, b in rows], np.int64)
    want = np.clip(energy + rewards, 0.0, 200.0)
    shown = np.zeros(len(rows))
    dying = _spend(energy, rewards, 200.0, shown, birth, step, 0.0, 10)
    assert energy.tobytes() == want.tobytes() and shown.tobytes() == want.tobytes()
    assert dying == np.count_nonzero((want <= 0.0) & (step - birth > 10))
