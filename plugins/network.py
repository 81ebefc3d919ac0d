"""Recurrent networks of one fixed random structure (FAEA, thesis §8.3, notes §5.3).

A structure grows NEAT-style from the minimal network (bias and inputs
wired to every output): `add_nodes` times a random enabled connection is
split by a new hidden node (the incoming half gets weight 1, the outgoing
half the old weight, the old connection is disabled), then
`add_connections` times a new connection joins two unconnected nodes,
recurrent (towards an earlier or the same node) with probability
`recurrent_probability`. Nodes are laid out as [bias, inputs, outputs,
hidden]; every non-input node applies tanh (NEAT's `fsigmoid` in the FAEA
code is tanh).

The `fixed-topology-network` controller draws one structure for the whole
population; a genome is the weight vector of its enabled connections.
Updates are synchronous: every node reads the previous state of its
sources. `evaluate` relaxes the network `relaxation` times per input from a
flushed state (the FAEA code activates 31 times), `forward` takes one
update per control step and keeps the state.
"""

from __future__ import annotations

from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Controller, at_least, between, hookimpl, param


@attrs.frozen
class Structure:
    """A network structure: enabled connections `src -> dst` over the nodes.

    Nodes: 0 is the bias (always 1), 1..n_inputs the inputs, then the
    outputs, then the hidden nodes.
    """

    n_inputs: int
    n_outputs: int
    n_hidden: int
    src: np.ndarray  # (C,) int64
    dst: np.ndarray  # (C,) int64

    @property
    def n_nodes(self) -> int:
        """Bias, inputs, outputs and hidden nodes."""
        return 1 + self.n_inputs + self.n_outputs + self.n_hidden

    @property
    def first_free(self) -> int:
        """Index of the first node that is computed (the first output)."""
        return 1 + self.n_inputs

    @property
    def outputs(self) -> np.ndarray:
        """Indices of the output nodes."""
        return np.arange(self.first_free, self.first_free + self.n_outputs)


def random_structure(
    rng: np.random.Generator,
    n_inputs: int,
    n_outputs: int,
    add_nodes: int,
    add_connections: int,
    recurrent_probability: float,
) -> tuple[Structure, np.ndarray]:
    """Grow a structure (see the module docstring); return it and its weights."""
    n_fixed = 1 + n_inputs
    outputs = list(range(n_fixed, n_fixed + n_outputs))
    rank = {i: 0.0 for i in range(n_fixed)} | {o: 1.0 for o in outputs}
    links = [[i, o, rng.uniform(-1, 1), True] for i in range(n_fixed) for o in outputs]
    for _ in range(add_nodes):
        enabled = [k for k, link in enumerate(links) if link[3]]
        k = enabled[rng.integers(len(enabled))]
        s, d, w, _ = links[k]
        links[k][3] = False
        h = len(rank)
        rank[h] = (rank[s] + rank[d]) / 2
        links += [[s, h, 1.0, True], [h, d, w, True]]
    for _ in range(add_connections):
        pair = _free_pair(rng, rank, links, n_fixed, recurrent_probability)
        if pair is not None:
            links.append([pair[0], pair[1], rng.uniform(-1, 1), True])
    kept = [link for link in links if link[3]]
    structure = Structure(
        n_inputs,
        n_outputs,
        len(rank) - n_fixed - n_outputs,
        np.array([link[0] for link in kept], np.int64),
        np.array([link[1] for link in kept], np.int64),
    )
    return structure, np.array([link[2] for link in kept], float)


def _free_pair(rng, rank, links, n_fixed, recurrent_probability):
    """A random unconnected (src, dst); recurrent with the given probability."""
    taken = {(link[0], link[1]) for link in links}
    nodes = list(rank)
    forward, recurrent = [], []
    for s in nodes:
        for d in nodes[n_fixed:]:
            if (s, d) in taken:
                continue
            (recurrent if rank[s] >= rank[d] else forward).append((s, d))
    want, other = (
        (recurrent, forward)
        if rng.random() < recurrent_probability
        else (forward, recurrent)
    )
    pool = want or other
    return pool[rng.integers(len(pool))] if pool else None


@numba.njit(cache=True, parallel=True)
def relax(weights, src, dst, n_nodes, first_free, inputs, iterations, outputs):
    """Outputs of every network for every input, each from a flushed state.

    weights (N, C); inputs (N, S, n_inputs) -> (N, S, len(outputs)). The
    state is laid out (node, sample) so the inner loop runs over samples.
    """
    n, n_samples, n_in = inputs.shape
    out = np.empty((n, n_samples, outputs.shape[0]))
    for r in numba.prange(n):
        state = np.zeros((n_nodes, n_samples))
        acc = np.empty((n_nodes, n_samples))
        state[0, :] = 1.0
        for i in range(n_in):
            state[1 + i, :] = inputs[r, :, i]
        for _ in range(iterations):
            acc[:, :] = 0.0
            for c in range(src.shape[0]):
                w = weights[r, c]
                a = acc[dst[c]]
                b = state[src[c]]
                for s in range(n_samples):
                    a[s] += w * b[s]
            for k in range(first_free, n_nodes):
                for s in range(n_samples):
                    state[k, s] = np.tanh(acc[k, s])
        for o in range(outputs.shape[0]):
            out[r, :, o] = state[outputs[o]]
    return out


@numba.njit(cache=True)
def step_networks(weights, src, dst, first_free, state, inputs, outputs, out):
    """One synchronous update of every robot's network (state kept)."""
    n, n_nodes = state.shape
    acc = np.zeros(n_nodes)
    for r in range(n):
        state[r, 0] = 1.0
        for i in range(inputs.shape[1]):
            state[r, 1 + i] = inputs[r, i]
        acc[:] = 0.0
        for c in range(src.shape[0]):
            acc[dst[c]] += weights[r, c] * state[r, src[c]]
        for k in range(first_free, n_nodes):
            state[r, k] = np.tanh(acc[k])
        for o in range(outputs.shape[0]):
            out[r, o] = state[r, outputs[o]]


@attrs.frozen
class FixedTopologyParams:
    """Parameters of `fixed-topology-network`."""

    add_nodes: int = param(
        15, help="hidden nodes added by splitting connections", validator=at_least(0)
    )
    add_connections: int = param(
        30, help="connections added between unconnected nodes", validator=at_least(0)
    )
    recurrent_probability: float = param(
        0.2,
        help="probability that an added connection is recurrent",
        validator=between(0, 1),
    )
    relaxation: int = param(
        31,
        help="synchronous updates per input in evaluate() (FAEA code: 31)",
        validator=at_least(1),
    )
    init_range: float = param(
        1.0, help="founders' weights are uniform in [-init_range, init_range]",
        validator=at_least(0),
    )  # fmt: skip
    init_interval: Literal["symmetric", "positive"] = param(
        "symmetric",
        help="symmetric: founders' weights in [-init_range, init_range]; "
        "positive: in [0, init_range) (the FAEA code's founders)",
    )


class FixedTopologyNetwork(Controller):
    """One random recurrent tanh structure shared by all; genomes are its weights."""

    robot_rows = frozenset({"weights", "state", "_out"})

    name = "fixed-topology-network"
    Params = FixedTopologyParams
    transient = frozenset({"structure"})  # drawn once in setup, never changed

    def setup(self, n_robots, n_inputs, n_outputs) -> None:
        p = self.params
        self.structure, _ = random_structure(
            self.rng,
            n_inputs,
            n_outputs,
            p.add_nodes,
            p.add_connections,
            p.recurrent_probability,
        )
        self.genome_size = len(self.structure.src)
        self.weights = np.zeros((n_robots, self.genome_size))
        self.state = np.zeros((n_robots, self.structure.n_nodes))
        self._out = np.zeros((n_robots, n_outputs))

    def random_genomes(self, n: int) -> np.ndarray:
        r = self.params.init_range
        low = 0.0 if self.params.init_interval == "positive" else -r
        return self.rng.uniform(low, r, (n, self.genome_size))

    def load(self, robots, genomes) -> None:
        self.weights[robots] = genomes
        self.state[robots] = 0.0  # a new controller starts from rest

    def forward(self, inputs: np.ndarray) -> np.ndarray:
        s = self.structure
        step_networks(
            self.weights, s.src, s.dst, s.first_free, self.state,
            inputs, s.outputs, self._out,
        )  # fmt: skip
        return self._out

    def evaluate(self, inputs: np.ndarray) -> np.ndarray:
        s = self.structure
        return relax(
            self.weights, s.src, s.dst, s.n_nodes, s.first_free,
            np.ascontiguousarray(inputs, float), self.params.relaxation, s.outputs,
        )  # fmt: skip


@hookimpl
def swarmkit_register_components():
    return [FixedTopologyNetwork]
