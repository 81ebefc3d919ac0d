"""odNEAT: online distributed NEAT (thesis ch. 7, Alg. 7.1, notes §3).

Every robot carries an active genome, a virtual energy e (starts at
e_init, clamped to [0, e_max]; the task's reward is Δe), a fitness f (the
running mean of e sampled every `fitness_every` cycles, starting from
e_init), a local population P of at most |P| genomes with their fitness,
a speciation of P, and a tabu list. Each cycle:

1. it broadcasts (genome, energy, marker counters) to the robots its rays
   touch with probability F(S_a) / Σ F(S) over the species of its own P;
2. a receiver first merges marker counters (every message), then inserts
   the genome if the tabu list approves it (no entry within
   `tabu_threshold`; matching entries get their timeout reset, the others
   lose one unit per check and expire) and P accepts it (room, or a
   non-active member less fit than the received energy);
3. once e <= `energy_threshold` and the robot is past its maturation
   period T_m, the active genome goes to P and the tabu list, and an
   offspring becomes active: a species by roulette on F(S), two parents by
   binary tournaments in it, crossover with p_mate, mutation with
   p_mutate (add node with p_node, else add link with p_conn, else
   weights with p_w). It enters P unconditionally, evicting the least fit
   member to the tabu list when P is full; P is re-speciated.

Species: walk P in insertion order and join the first species whose
representative (its oldest member) is within `compatibility`; species
fitness is mean(f)/|S| (the code's double sharing) or plain mean.
Departures from the code are in docs/user-guide.md, "Fidelity".
"""

from __future__ import annotations

import math
from functools import partial
from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import (
    STEP_EVENTS,
    Births,
    ComponentSpec,
    Controller,
    Evaluations,
    Kernel,
    Strategy,
    StrategyEvents,
    at_least,
    component,
    draws,
    hookimpl,
    param,
)
from swarmkit_plugins import neat
from swarmkit_plugins import odneat_populations as local
from swarmkit_plugins.odneat_populations import GenomeStore, LocalPopulations

_NOTHING = StrategyEvents()
STEEPNESS = 4.924273  # NEAT's steepened sigmoid


# -- the batched phenotype -----------------------------------------------------


@attrs.frozen
class NeatNetworkParams:
    """Parameters of `neat-network`."""

    weight_clip: float = param(
        10.0, help="founders' weights N(0, 1) are clipped to +-weight_clip",
        validator=at_least(0),
    )  # fmt: skip


class NeatNetwork(Controller):
    """NEAT genomes compiled to padded dense weight matrices, one per robot.

    Node order per robot: bias, inputs, outputs, hidden (by marker);
    W[r, target, source] holds the enabled links. One control cycle is one
    synchronous update of every neuron (NEAT's steepened sigmoid) from the
    previous state; outputs are mapped to [-1, 1] as 2 (o - 1/2). A
    robot's update touches only its own genome's nodes, in the fused pass
    (`kernel`) or in a loop over the swarm (`forward`). Only robots whose
    genome changed are recompiled; the matrices grow when a genome
    outgrows them (and the kernel is asked for again).
    """

    name = "neat-network"
    genome_family = "neat"
    Params = NeatNetworkParams

    def setup(self, n_robots, n_inputs, n_outputs) -> None:
        self.n_inputs, self.n_outputs = n_inputs, n_outputs
        self.first_free = 1 + n_inputs
        self.genome_size = 0  # variable: genomes are neat.Genome objects
        #: nodes of each robot's genome (the rest of its matrix is unused)
        self.size = np.full(n_robots, 1 + n_inputs + n_outputs, np.int64)
        self._out = np.zeros((n_robots, n_outputs))
        self._alloc(n_robots, 1 + n_inputs + n_outputs + 8)

    def _alloc(self, n, size) -> None:
        old_w = getattr(self, "weights", None)
        old_s = getattr(self, "state", None)
        self.weights = np.zeros((n, size, size))
        self.state = np.zeros((n, size))
        self._act = np.zeros((n, size))
        if old_w is not None:
            k = old_w.shape[1]
            self.weights[:, :k, :k] = old_w
            self.state[:, :k] = old_s
            self.kernel_epoch += 1  # the kernel's arrays were replaced

    @classmethod
    def genome_graph(cls, values):
        return neat.to_networkx(neat.decode(values))

    def random_genomes(self, n: int) -> list:
        return [
            neat.initial_genome(self.n_inputs, self.n_outputs, self.rng,
                                self.params.weight_clip)
            for _ in range(n)
        ]  # fmt: skip

    def load(self, robots, genomes) -> None:
        for r, genome in zip(np.asarray(robots).tolist(), genomes, strict=True):
            size = len(genome.node_key)
            if size > self.weights.shape[1]:
                self._alloc(self.weights.shape[0], max(size, 2 * self.weights.shape[1]))
            g = genome
            _install(self.weights, self.state, self.size, r, g.node_key, g.node_kind,
                     g.src, g.dst, g.weight, g.enabled)  # fmt: skip

    def forward(self, inputs: np.ndarray) -> np.ndarray:
        _forward_all(inputs, self._out, *self.kernel(None).args)
        return self._out

    def kernel(self, world) -> Kernel:
        return Kernel(_forward_robot, (self.state, self._act, self.weights,
                                       self.size, self.first_free),
                      concurrent=True)  # fmt: skip


@numba.njit(cache=True)
def _install(weights, state, size, r, node_key, node_kind, src, dst, weight, enabled):
    """Robot r's matrix from a genome: nodes laid out as bias, inputs and
    outputs (by marker), then hidden ones (by marker); W[target, source]
    sums the enabled links' weights in gene order; the state starts at rest."""
    n = node_key.shape[0]
    at = np.empty(n, np.int64)  # node p's place in the layout
    k = 0
    for p in range(n):
        if node_kind[p] != neat.HIDDEN:
            at[p] = k
            k += 1
    for p in range(n):
        if node_kind[p] == neat.HIDDEN:
            at[p] = k
            k += 1
    weights[r] = 0.0
    state[r] = 0.0
    for g in range(src.shape[0]):
        if enabled[g]:  # node_key is sorted: a marker's node by bisection
            t = at[np.searchsorted(node_key, dst[g])]
            s = at[np.searchsorted(node_key, src[g])]
            weights[r, t, s] += weight[g]
    size[r] = n


@numba.njit(cache=True)
def _forward_robot(i, x, y, state, act, weights, size, first_free):
    """One synchronous update of robot i's network: bias and inputs set,
    every computed node from the previous state, y = 2 (outputs - 1/2)."""
    state[i, 0] = 1.0
    for k in range(x.shape[0]):
        state[i, 1 + k] = x[k]
    m = size[i]
    for j in range(first_free, m):
        a = 0.0
        for k in range(m):
            a += weights[i, j, k] * state[i, k]
        act[i, j] = a
    for j in range(first_free, m):
        state[i, j] = 1.0 / (1.0 + math.exp(-STEEPNESS * act[i, j]))
    for o in range(y.shape[0]):
        y[o] = 2.0 * state[i, first_free + o] - 1.0


@numba.njit(cache=True)
def _forward_all(inputs, outputs, state, act, weights, size, first_free):
    """`_forward_robot` for every robot (the batch `forward`)."""
    for i in range(inputs.shape[0]):
        _forward_robot(i, inputs[i], outputs[i], state, act, weights, size,
                       first_free)  # fmt: skip


# -- the strategy ------------------------------------------------------------


#: The tuned parameter sets of the research code (notes §3.2), by file name.
#: The thesis's Table 7.2 labels gcNavTune "Navigation" and odNNavTune
#: "Collection"; the code tuned odNNavTune (timestamps) on navigation and
#: odNForTune (not in the thesis) on foraging. Keys: the parameters below.
PRESETS: dict[str, dict[str, float]] = {
    "gcNavTune": dict(p_mate=0.842, p_mutate=0.154, p_weight=0.575, p_node=0.057,
                      p_conn=0.184, p_recur=0.376, sigma=0.442, maturation=19,
                      population_size=5),
    "odNNavTune": dict(p_mate=0.212, p_mutate=0.244, p_weight=0.559, p_node=0.422,
                       p_conn=0.275, p_recur=0.526, sigma=0.114, maturation=27,
                       population_size=7),
    "odNForTune": dict(p_mate=0.085, p_mutate=0.784, p_weight=0.864, p_node=0.162,
                       p_conn=0.583, p_recur=0.541, sigma=0.62, maturation=5,
                       population_size=6),
}  # fmt: skip


def _probability(name: str, help: str):
    def check(instance, attribute, value):
        if value is not None and not 0 <= value <= 1:
            from swarmkit.params import InvalidParam

            raise InvalidParam(name, f"must be a number in [0, 1]; got {value!r}")

    return param(None, help=f"{help} (default: from the preset)", validator=check)


def _from_preset(help: str, unit: str = ""):
    return param(None, help=f"{help} (default: from the preset)", unit=unit)


@attrs.frozen
class OdNeatParams:
    """Parameters of `odneat`. The nine tuned ones default to `preset`'s
    values; a value given in the scenario overrides its preset's."""

    preset: Literal["gcNavTune", "odNNavTune", "odNForTune"] = param(
        "odNNavTune",
        help="tuned set of the research code: odNNavTune (navigation, thesis "
        "Table 7.2 'Collection' column), gcNavTune (thesis 'Navigation' "
        "column), odNForTune (foraging, not in the thesis)",
    )
    p_mate: float | None = _probability("p_mate", "crossover probability")
    p_mutate: float | None = _probability("p_mutate", "mutation probability")
    p_node: float | None = _probability("p_node", "add-node probability")
    p_conn: float | None = _probability("p_conn", "add-link probability")
    p_recur: float | None = _probability("p_recur", "recurrent share of added links")
    p_weight: float | None = _probability("p_weight", "weight-mutation probability")
    sigma: float | None = _from_preset("weight mutation sigma")
    maturation: int | None = _from_preset("T_m, protection after birth", "cycles")
    population_size: int | None = _from_preset("|P|, local population capacity")
    energy_init: float = param(100.0, help="e_init", validator=at_least(0))
    energy_max: float = param(200.0, help="e_max", validator=at_least(0))
    energy_threshold: float = param(0.0, help="replacement when e <= this")
    weight_clip: float = param(10.0, help="weights stay in +-weight_clip",
                               validator=at_least(0))  # fmt: skip
    compatibility: float = param(3.0, help="species threshold delta",
                                 validator=at_least(0))  # fmt: skip
    tabu_threshold: float = param(1.0, help="tabu rejects genomes closer than this",
                                  validator=at_least(0))  # fmt: skip
    tabu_timeout: int = param(50, help="tabu entry lifetime, in received-genome checks",
                              validator=at_least(1))  # fmt: skip
    c_excess: float = param(0.5, help="c1 of eq. 7.1", validator=at_least(0))
    c_disjoint: float = param(1.5, help="c2 of eq. 7.1", validator=at_least(0))
    c_weight: float = param(0.4, help="c3 of eq. 7.1", validator=at_least(0))
    weight_term: Literal["sum", "mean"] = param(
        "sum", help="W of eq. 7.1: sum of |dw| (the code) or mean (the thesis)"
    )
    fitness_every: int = param(10, help="energy sampling period of f", unit="cycles",
                               validator=at_least(1))  # fmt: skip
    received_fitness: Literal["mean", "latest"] = param(
        "mean",
        help="a genome heard again: running mean of the received energies, or "
        "latest (the code's effective behaviour)",
    )
    species_fitness: Literal["shared", "mean"] = param(
        "shared", help="F(S): mean(f)/|S| (the code) or mean(f)"
    )
    add_tries: int = param(20, help="attempts to find a link to add or split",
                           validator=at_least(1))  # fmt: skip
    marker: ComponentSpec = component(
        "marker", "gene-clocks", help="innovation markers"
    )

    def __attrs_post_init__(self):
        for key, value in PRESETS[self.preset].items():
            if getattr(self, key) is None:
                object.__setattr__(self, key, value)  # frozen: fill once
        if self.sigma < 0 or self.maturation < 0 or self.population_size < 1:
            from swarmkit.params import InvalidParam

            raise InvalidParam(
                "population_size", "sigma and maturation must be >= 0, "
                "population_size >= 1",
            )  # fmt: skip


class OdNeat(Strategy):
    """odNEAT with virtual energy, local populations, species, tabu lists."""

    name = "odneat"
    genome_families = frozenset({"neat"})
    measure_meanings = {
        "swarm_fitness": ("mean fitness over robots (thesis eq. 7.4)", ""),
        "marker_conflicts": (
            "innovation markers naming different connections (collisions)",
            "markers",
        ),
        "mean_energy": ("mean energy over robots", "energy"),
        "species_per_robot": ("mean number of species in a robot's population", ""),
        "population_per_robot": ("mean population size of a robot", "genomes"),
        "controller_size": ("mean number of genes of the running genomes", "genes"),
        "hidden_neurons": ("mean hidden neurons of the running genomes", "neurons"),
    }
    Params = OdNeatParams
    # saved by checkpoint_state as plain data
    transient = frozenset({"store", "populations", "_draws", "_kernel", "_ending"})

    def checkpoint_state(self) -> dict:
        """The arrays, plus every stored genome's genes and the robots'
        populations, species and tabu lists as arrays."""
        state = super().checkpoint_state()
        state["store"] = {
            gid: attrs.asdict(g, recurse=False) for gid, g in self.store.items()
        }
        state["populations"] = self.populations.state()
        return state

    def restore_state(self, state: dict) -> None:
        state = dict(state)
        store = state.pop("store")
        populations = state.pop("populations", None)
        robots = state.pop("robots", None)  # written before the arrays: lists
        super().restore_state(state)
        self.store = GenomeStore()
        for g, genes in store.items():
            self.store[int(g)] = neat.Genome(**genes)
        self.populations = self._new_populations()
        if populations is not None:
            self.populations.restore(populations)
        for r, saved in enumerate(robots or ()):
            population = {int(g): list(e) for g, e in saved["population"].items()}
            self.populations.load_lists(r, population, saved["species"], saved["tabu"])

    def _new_populations(self) -> LocalPopulations:
        p = self.params
        settings = (
            float(p.c_excess), float(p.c_disjoint), float(p.c_weight),
            p.weight_term == "mean", float(p.compatibility),
            float(p.tabu_threshold), int(p.tabu_timeout),
            p.species_fitness == "shared", p.received_fitness == "latest",
            int(p.population_size),
        )  # fmt: skip
        return LocalPopulations(self.n, int(p.population_size), settings)

    def setup(self, run) -> StrategyEvents:
        p = self.params
        self.run = run
        self.world = run.world
        self.controller = run.controller
        n = run.n_robots
        self.n = n
        c = self.controller
        self.marker = run.build(p.marker, "evolution.marker")
        self.marker.setup(
            n,
            1 + c.n_inputs + c.n_outputs,
            neat.n_initial_links(c.n_inputs, c.n_outputs),
        )
        founders = c.random_genomes(n)
        self.ids = run.new_genome_ids(n)
        self.store = GenomeStore()
        for gid, genome in zip(self.ids.tolist(), founders, strict=True):
            self.store[gid] = genome
        self.energy = np.full(n, p.energy_init)
        self.fitness = np.full(n, p.energy_init)
        self.samples = np.ones(n)
        self.birth = np.zeros(n, np.int64)
        self.generation = np.zeros(n, np.int64)
        self.populations = self._new_populations()
        self.populations.found(self.ids, p.energy_init)
        self.broadcast_p = np.zeros(n)
        local.set_active_fitness(
            self.populations.arrays(), self.populations.settings, self.ids,
            self.fitness, self.broadcast_p,
        )  # fmt: skip
        self.active = np.ones(n, bool)
        self.generations_completed = 0
        self.world.robot_state["energy"] = self.energy.copy()
        c.load(np.arange(n), founders)
        births = Births.founders(self.ids, (neat.encode(g) for g in founders))
        return StrategyEvents(births=births, loaded=np.arange(n))

    @property
    def genome_ids(self) -> np.ndarray:
        """The active genome of each robot."""
        return self.ids

    @property
    def current_fitness(self) -> np.ndarray:
        """f, the running mean of the sampled energy (thesis §7.2)."""
        return self.fitness

    # -- the cycle ---------------------------------------------------------------
    def step(self, step, rewards, senders, receivers) -> StrategyEvents:
        p = self.params
        dying = _spend(self.energy, rewards, p.energy_max,
                       self.world.robot_state["energy"], self.birth, step,
                       p.energy_threshold, p.maturation)  # fmt: skip
        if step % p.fitness_every == 0:
            self._sample_fitness()
        if len(senders):
            # room for every message, sent or not: what the step kernel
            # checks, so that it need not decline the next such step
            self.populations.make_room(receivers)
            sending = self.rng.random(self.n) < self.broadcast_p
            ok = sending[senders]
            if ok.any():
                self._deliver(senders[ok], receivers[ok])
        if not dying:  # neither reception nor sampling changes energy or birth
            return _NOTHING
        return self._replace_ended(step)

    def _replace_ended(self, step) -> StrategyEvents:
        """Replace every robot whose life ends at `step`: energy at the
        threshold, past its maturation."""
        p = self.params
        dead = (self.energy <= p.energy_threshold) & (step - self.birth > p.maturation)
        return self._replace(step, np.flatnonzero(dead))

    def step_kernel(self) -> Kernel:
        """A step's energy, sampled fitness, broadcast draws (the same
        draws), the marker's reception and the deliveries (`_odneat_step`),
        when every receiver's tabu row has room for its messages (else it
        declines to Python); a step in which lives end also ends the call,
        and `kernel_events` replaces those robots in Python. The same
        object while the arrays stay the same."""
        p, pops, store = self.params, self.populations, self.store
        key = (p, self.rng, self.marker, *pops.arrays(), *store.arrays())
        cached = getattr(self, "_kernel", None)
        if (
            cached is not None
            and len(cached[0]) == len(key)
            and all(a is b for a, b in zip(cached[0], key, strict=True))
        ):
            return cached[1]
        self._ending = np.full(1, -1, np.int64)  # the step lives ended, if any
        kernel = Kernel(_odneat_step, (
            self.energy, float(p.energy_max), self.world.robot_state["energy"],
            self.birth, float(p.energy_threshold), int(p.maturation),
            int(p.fitness_every), self.fitness, self.samples, self.ids,
            self.broadcast_p, self._source(), pops.arrays(), store.arrays(),
            pops.settings, self.marker.receive_kernel(), self._ending,
        ))  # fmt: skip
        self._kernel = (key, kernel)
        return kernel

    def kernel_events(self, step) -> list[tuple[int, StrategyEvents]]:
        """The replacements of the step in which the kernel saw lives end
        (the call's last), done here as `step` does them."""
        ending = getattr(self, "_ending", None)
        if ending is None or ending[0] < 0:
            return []
        at = int(ending[0])
        ending[0] = -1
        return [(at, self._replace_ended(at))]

    def _source(self) -> np.ndarray:
        """`draws.source` of this strategy's generator, made once per
        generator (the same array keeps the step kernel the same)."""
        cached = getattr(self, "_draws", None)
        if cached is None or cached[0] is not self.rng:
            cached = self._draws = (self.rng, draws.source(self.rng))
        return cached[1]

    def _sample_fitness(self) -> None:
        self.samples += 1
        self.fitness += (self.energy - self.fitness) / self.samples
        local.set_active_fitness(
            self.populations.arrays(), self.populations.settings, self.ids,
            self.fitness, self.broadcast_p,
        )  # fmt: skip

    def _deliver(self, senders, receivers) -> None:
        self.marker.receive(receivers, senders)
        self.populations.make_room(receivers)  # the step made room; a test may not
        local.deliver(
            self.populations.arrays(), self.store.arrays(), self.populations.settings,
            self.ids, senders, receivers, self.energy, self.broadcast_p,
        )  # fmt: skip

    # -- local population ----------------------------------------------------------
    # One robot at a time (tests, offspring); a step's receptions run in
    # `local.deliver`, a birth's bookkeeping in `local.settle`.
    def distance(self, a: int, b: int) -> float:
        """Genotypic distance (eq. 7.1) of two stored genomes."""
        return local.distance(self.store.arrays(), self.populations.settings, a, b)

    def _tabu_approves(self, r: int, gid: int) -> bool:
        return local.tabu_approves(self.populations.arrays(), self.store.arrays(),
                                     self.populations.settings, r, gid)  # fmt: skip

    def _accepts(self, r: int, energy: float) -> bool:
        return local.accepts(self.populations.arrays(), self.populations.settings,
                               int(self.ids[r]), r, float(energy))  # fmt: skip

    def _insert(self, r: int, gid: int, energy: float) -> None:
        self.populations.widen(int(self.populations.tabu_size[r]) + 1)
        local.insert(self.populations.arrays(), self.store.arrays(),
                       self.populations.settings, int(self.ids[r]), r, gid,
                       float(energy))  # fmt: skip

    def _to_tabu(self, r: int, gid: int) -> None:
        self.populations.widen(int(self.populations.tabu_size[r]) + 1)
        local.to_tabu(self.populations.arrays(), self.populations.settings, r, gid)

    def species_fitness(self, r: int) -> np.ndarray:
        """F(S) of each species of robot r."""
        out = np.empty(self.populations.gid.shape[1])
        k = local.species_fitness(self.populations.arrays(),
                                    self.populations.settings, r, out)  # fmt: skip
        return out[:k]

    def _broadcast_probability(self, r: int) -> float:
        scratch = np.empty(self.populations.gid.shape[1])
        return local.broadcast_probability(
            self.populations.arrays(), self.populations.settings, int(self.ids[r]),
            r, scratch,
        )  # fmt: skip

    # -- end of life ---------------------------------------------------------------
    def _replace(self, step, robots) -> StrategyEvents:
        p = self.params
        old_ids = self.ids[robots].copy()
        evaluations = Evaluations(
            robots.copy(), self.generation[robots].copy(), old_ids,
            self.fitness[robots].copy(), step,
        )  # fmt: skip
        ids = self.run.new_genome_ids(len(robots))
        children, parents, parent_fitness = [], [], []
        # each birth adds at most two tabu entries (the parent, an eviction)
        self.populations.widen(int(self.populations.tabu_size[robots].max()) + 2)
        pops, cfg = self.populations.arrays(), self.populations.settings
        src = self._source()
        for r, gid in zip(robots.tolist(), ids.tolist(), strict=True):
            # reads robot r's P only, which no other birth of the step
            # changes: the births settle after, in one call
            child, pair, f = self._offspring(r, step, src)
            self.store[gid] = child
            children.append(child)
            parents.append(pair)
            parent_fitness.append(f)
        local.settle_all(pops, self.store.arrays(), cfg, robots, old_ids, ids,
                         p.energy_init, self.broadcast_p)  # fmt: skip
        self.ids[robots] = ids
        self.energy[robots] = p.energy_init
        self.world.robot_state["energy"][robots] = p.energy_init
        self.fitness[robots] = p.energy_init
        self.samples[robots] = 1
        self.birth[robots] = step
        self.generation[robots] += 1
        self.generations_completed = int(self.generation.min())
        self.controller.load(robots, children)
        self._prune()
        births = Births(
            ids, robots.copy(), tuple(parents),
            tuple(neat.encode(g) for g in children), step,
            parent_fitness=np.array(parent_fitness),
        )  # fmt: skip
        return StrategyEvents(births=births, evaluations=evaluations, loaded=robots)

    def _offspring(self, r, step, src):
        """Species roulette, two binary tournaments, crossover, mutation
        (`src`: this generator's `draws.source`)."""
        p, rng = self.params, self.rng
        p1, p2, f1, f2 = local.pick_parents(
            src, self.populations.arrays(), self.populations.settings, r
        )
        child = self.store[p1]
        pair: tuple[int, ...] = (p1,)
        if p1 != p2 and rng.random() < p.p_mate:
            child = neat.crossover(child, f1, self.store[p2], f2, rng)
            pair = (p1, p2)
        if rng.random() < p.p_mutate:
            child = self._mutate(child, r, step, src)
        return child, pair, f1

    def _mutate(self, genome, robot, step, src):
        """Alg. 7.2: add node, else add link, else weights (one branch)."""
        p, rng = self.params, self.rng
        new_link = partial(self.marker.new_link, robot, step)
        if rng.random() < p.p_node:
            new_node = partial(self.marker.new_node, robot, step)
            grown = neat.add_node(genome, rng, new_node, new_link, p.add_tries, src)
        elif rng.random() < p.p_conn:
            grown = neat.add_link(genome, rng, p.p_recur, new_link, p.add_tries, src)
        elif rng.random() < p.p_weight:
            grown = neat.mutate_weights(genome, rng, p.sigma, p.weight_clip)
        else:
            grown = None
        return genome if grown is None else grown

    def _prune(self) -> None:
        """Forget genomes no robot holds any more."""
        if len(self.store) < 4 * self.n * (self.params.population_size + 2):
            return
        pops = self.populations
        held = pops.gid[np.arange(pops.gid.shape[1]) < pops.size[:, None]]
        noted = pops.tabu_gid[
            np.arange(pops.tabu_gid.shape[1]) < pops.tabu_size[:, None]
        ]
        self.store.keep_only(
            set(self.ids.tolist()) | set(held.tolist()) | set(noted.tolist())
        )

    # -- measures ------------------------------------------------------------------
    def sample(self) -> dict[str, float]:
        """Eq. 7.4 swarm fitness (mean f over robots) and the ch.7 measures."""
        genomes = [self.store[g] for g in self.ids.tolist()]
        sizes, hidden = _sizes(genomes)
        conflicts = _marker_conflicts(genomes)
        return {
            "marker_conflicts": float(conflicts),
            "swarm_fitness": float(self.fitness.mean()),
            "mean_energy": float(self.energy.mean()),
            "species_per_robot": float(np.mean(self.populations.n_species)),
            "population_per_robot": float(np.mean(self.populations.size)),
            "controller_size": float(np.mean(sizes)),
            "hidden_neurons": float(np.mean(hidden)),
        }


@numba.njit(cache=True)
def _odneat_step(step, rewards, senders, receivers, energy, e_max, shown, birth,
                 threshold, maturation, fitness_every, fitness, samples, ids,
                 broadcast_p, src, pops, pool, cfg, receive, receive_args,
                 ending):  # fmt: skip
    """`OdNeat.step` up to its replacements: 1; `STEP_EVENTS` with the step
    in `ending[0]` when lives end (Python replaces those robots); or 0
    having changed nothing when a receiver's tabu row could overflow with
    its messages, sent or not (Python grows it, `make_room`, first)."""
    n = energy.shape[0]
    m = senders.shape[0]
    if m:
        tabu_size, width = pops[8], pops[6].shape[1]
        room = np.zeros(n, np.int64)
        for j in range(m):
            room[receivers[j]] += 1
        for i in range(n):
            if tabu_size[i] + room[i] > width:
                return 0
    dying = _spend(energy, rewards, e_max, shown, birth, step, threshold, maturation)
    if step % fitness_every == 0:
        for i in range(n):
            samples[i] += 1
            fitness[i] += (energy[i] - fitness[i]) / samples[i]
        local.set_active_fitness(pops, cfg, ids, fitness, broadcast_p)
    if m:
        sending = np.empty(n, np.bool_)
        for i in range(n):  # rng.random(n) < broadcast_p
            sending[i] = draws.random(src) < broadcast_p[i]
        k = 0
        for j in range(m):
            k += sending[senders[j]]
        if k:
            s_ok = np.empty(k, np.int64)
            r_ok = np.empty(k, np.int64)
            k = 0
            for j in range(m):
                if sending[senders[j]]:
                    s_ok[k], r_ok[k] = senders[j], receivers[j]
                    k += 1
            receive(r_ok, s_ok, *receive_args)
            local.deliver(pops, pool, cfg, ids, s_ok, r_ok, energy, broadcast_p)
    if dying:
        ending[0] = step
        return STEP_EVENTS
    return 1


@numba.njit(cache=True)
def _spend(energy, rewards, e_max, shown, birth, step, threshold, maturation):
    """e <- clip(e + Δe, 0, e_max) with np.clip's comparisons (a -0.0 or a
    NaN stays as it is), copied to the sensor's array; returns how many
    robots are at the energy threshold past their maturation."""
    dying = 0
    for i in range(energy.shape[0]):
        e = energy[i] + rewards[i]
        if e < 0.0:
            e = 0.0
        if e > e_max:
            e = e_max
        energy[i] = e
        shown[i] = e
        if e <= threshold and step - birth[i] > maturation:
            dying += 1
    return dying


def _sizes(genomes) -> tuple[np.ndarray, np.ndarray]:
    """`Genome.size` and `Genome.n_hidden` of each genome, in one pass."""
    n = len(genomes)
    kinds = np.concatenate([g.node_kind for g in genomes])
    owner = np.repeat(np.arange(n), [len(g.node_kind) for g in genomes])
    enabled = np.concatenate([g.enabled for g in genomes])
    link_owner = np.repeat(np.arange(n), [len(g.enabled) for g in genomes])
    neurons = np.bincount(owner[kinds >= neat.OUTPUT], minlength=n)
    hidden = np.bincount(owner[kinds == neat.HIDDEN], minlength=n)
    return neurons + np.bincount(link_owner[enabled], minlength=n), hidden


def _marker_conflicts(genomes) -> int:
    """Markers that name more than one connection across the genomes."""
    key = np.concatenate([g.link_key for g in genomes])
    src = np.concatenate([g.src for g in genomes])
    dst = np.concatenate([g.dst for g in genomes])
    order = np.lexsort((dst, src, key))
    key, src, dst = key[order], src[order], dst[order]
    new = np.r_[True, (key[1:] != key[:-1]) | (src[1:] != src[:-1])
                | (dst[1:] != dst[:-1])]  # fmt: skip
    key = key[new]  # one row per distinct gene, sorted by marker
    return len(np.unique(key[1:][key[1:] == key[:-1]]))


@hookimpl
def swarmkit_register_components():
    return [NeatNetwork, OdNeat]
