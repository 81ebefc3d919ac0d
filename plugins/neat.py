"""NEAT genomes for odNEAT (thesis ch. 7, notes §3.7): genes, mutations,
crossover aligned by innovation markers, the genotypic distance of eq. 7.1.

A genome is two sorted gene lists. Node genes: a marker and a kind (bias,
input, output, hidden). Link genes: a marker, source and target node
markers, a weight, an enable flag and a recurrent flag. A marker is one
int64 that sorts like the thesis's innovation numbers: Gene Clocks'
⟨robot r, counter c⟩ is `c << 20 | (r + 1)` (counter first, then robot;
r = -1 for the genes every robot starts with), a timestamp is `t << 20`.
Equal markers mean the same gene; the `marker` plugins issue them.

Markers are unique within a genome: a structural mutation whose new
marker is already in the genome (possible only with unsynchronised
timestamps) is dropped. Genomes never change in place; every operator
returns a new one. They are
stored in run files as float64 arrays (`encode` / `decode`, no pickle);
markers stay exact below 2**53.
"""

from __future__ import annotations

from collections.abc import Callable

import attrs
import numba
import numpy as np

BIAS, INPUT, OUTPUT, HIDDEN = 0, 1, 2, 3
ROBOT_BITS = 20
MAX_ROBOTS = (1 << ROBOT_BITS) - 1


def marker(counter: int, robot: int) -> int:
    """The int64 marker of Gene Clock ⟨robot, counter⟩ (robot -1: shared)."""
    return (int(counter) << ROBOT_BITS) | (int(robot) + 1)


def marker_parts(key: int) -> tuple[int, int]:
    """(counter, robot) of a marker."""
    return int(key) >> ROBOT_BITS, (int(key) & MAX_ROBOTS) - 1


@attrs.frozen(eq=False)
class Genome:
    """Node and link genes, each list sorted by marker."""

    node_key: np.ndarray  # (n,) int64
    node_kind: np.ndarray  # (n,) int8: BIAS, INPUT, OUTPUT, HIDDEN
    link_key: np.ndarray  # (m,) int64
    src: np.ndarray  # (m,) int64 node markers
    dst: np.ndarray  # (m,) int64
    weight: np.ndarray  # (m,) float64
    enabled: np.ndarray  # (m,) bool
    recurrent: np.ndarray  # (m,) bool

    @property
    def n_hidden(self) -> int:
        """Hidden neurons."""
        return int(np.count_nonzero(self.node_kind == HIDDEN))

    @property
    def size(self) -> int:
        """Active controller size: neurons (outputs, hidden) + enabled links."""
        neurons = np.count_nonzero(self.node_kind >= OUTPUT)
        return int(neurons + np.count_nonzero(self.enabled))

    def with_links(self, **changes) -> Genome:
        """A copy with some link arrays replaced."""
        return attrs.evolve(self, **changes)


def _append(a: np.ndarray, *values) -> np.ndarray:
    """`a` with `values` appended, in `a`'s dtype (np.r_ without its cost)."""
    return np.concatenate([a, np.array(values, a.dtype)])


def _sorted_links(keys, src, dst, weight, enabled, recurrent) -> dict:
    order = np.argsort(np.asarray(keys, np.int64), kind="stable")
    return {
        "link_key": np.asarray(keys, np.int64)[order],
        "src": np.asarray(src, np.int64)[order],
        "dst": np.asarray(dst, np.int64)[order],
        "weight": np.asarray(weight, float)[order],
        "enabled": np.asarray(enabled, bool)[order],
        "recurrent": np.asarray(recurrent, bool)[order],
    }


def initial_genome(n_inputs: int, n_outputs: int, rng, clip: float = 10.0) -> Genome:
    """The shared starting perceptron: bias and inputs to every output.

    Node markers ⟨-1, 1..⟩ (bias, inputs, outputs), link markers ⟨-1, 1..N⟩,
    weights N(0, 1) clipped (the code's zero weights perturbed once).
    """
    n_nodes = 1 + n_inputs + n_outputs
    node_key = np.array([marker(c, -1) for c in range(1, n_nodes + 1)], np.int64)
    kind = np.array([BIAS] + [INPUT] * n_inputs + [OUTPUT] * n_outputs, np.int8)
    sources = node_key[: 1 + n_inputs]
    targets = node_key[1 + n_inputs :]
    src = np.repeat(sources, n_outputs)
    dst = np.tile(targets, len(sources))
    n = len(src)
    keys = [marker(c, -1) for c in range(1, n + 1)]
    weight = np.clip(rng.normal(0.0, 1.0, n), -clip, clip)
    links = _sorted_links(keys, src, dst, weight, np.ones(n, bool), np.zeros(n, bool))
    return Genome(node_key, kind, **links)


def n_initial_links(n_inputs: int, n_outputs: int) -> int:
    """Links of the initial genome (Gene Clocks start their counter there)."""
    return (1 + n_inputs) * n_outputs


NewMarker = Callable[[], int]


def _reaches(genome: Genome, start: int, goal: int) -> bool:
    """Whether `goal` can be reached from `start` along enabled links."""
    out: dict[int, list[int]] = {}
    for s, d, e in zip(
        genome.src.tolist(), genome.dst.tolist(), genome.enabled.tolist(), strict=True
    ):
        if e:
            out.setdefault(s, []).append(d)
    seen, stack = {start}, [start]
    while stack:
        node = stack.pop()
        if node == goal:
            return True
        for nxt in out.get(node, ()):
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return False


def is_recurrent(genome: Genome, src: int, dst: int) -> bool:
    """A link src -> dst is recurrent when it closes a cycle, is a self-loop
    or leaves an output node (notes §3.7)."""
    kind = dict(zip(genome.node_key.tolist(), genome.node_kind.tolist(), strict=True))
    return src == dst or kind[src] == OUTPUT or _reaches(genome, dst, src)


def add_node(genome: Genome, rng, new_node: NewMarker, new_link: NewMarker,
             tries: int = 20) -> Genome | None:  # fmt: skip
    """Split a random enabled link not leaving the bias (Alg. 7.2).

    The link is disabled; in -> new gets weight 1, new -> out the old
    weight; the first new link inherits the recurrent flag.
    """
    bias = genome.node_key[genome.node_kind == BIAS]
    candidates = np.flatnonzero(genome.enabled & ~np.isin(genome.src, bias))
    if len(candidates) == 0:
        return None
    pick = int(candidates[rng.integers(len(candidates))])
    del tries  # every candidate qualifies: no retry needed
    node = new_node()
    k1, k2 = new_link(), new_link()
    if node in genome.node_key or k1 in genome.link_key or k2 in genome.link_key:
        return None  # a marker collision (unsynchronised clocks): no innovation
    s, d = int(genome.src[pick]), int(genome.dst[pick])
    enabled = genome.enabled.copy()
    enabled[pick] = False
    links = _sorted_links(
        _append(genome.link_key, k1, k2),
        _append(genome.src, s, node),
        _append(genome.dst, node, d),
        _append(genome.weight, 1.0, genome.weight[pick]),
        _append(enabled, True, True),
        _append(genome.recurrent, genome.recurrent[pick], False),
    )
    order = np.argsort(_append(genome.node_key, node), kind="stable")
    return Genome(
        _append(genome.node_key, node)[order],
        _append(genome.node_kind, HIDDEN)[order],
        **links,
    )


def add_link(genome: Genome, rng, recurrent_probability: float,
             new_link: NewMarker, tries: int = 20) -> Genome | None:  # fmt: skip
    """Connect an unconnected pair; recurrent with `recurrent_probability`.

    Half of the recurrent attempts are self-loops. The target is never the
    bias or an input; the weight is uniform in (-1, 1). Up to `tries` draws.
    """
    keys = genome.node_key
    kinds = genome.node_kind
    targets = keys[kinds >= OUTPUT]
    taken = set(zip(genome.src.tolist(), genome.dst.tolist(), strict=True))
    want_recurrent = rng.random() < recurrent_probability
    for _ in range(tries):
        if want_recurrent and rng.random() < 0.5:
            s = d = int(targets[rng.integers(len(targets))])
        else:
            s = int(keys[rng.integers(len(keys))])
            d = int(targets[rng.integers(len(targets))])
        if (s, d) in taken:
            continue
        recurrent = is_recurrent(genome, s, d)
        if recurrent != want_recurrent:
            continue
        weight = rng.choice([-1.0, 1.0]) * rng.random()
        key = new_link()
        if key in genome.link_key:
            return None  # a marker collision (unsynchronised clocks): no innovation
        return genome.with_links(**_sorted_links(
            _append(genome.link_key, key), _append(genome.src, s),
            _append(genome.dst, d), _append(genome.weight, weight),
            _append(genome.enabled, True), _append(genome.recurrent, recurrent),
        ))  # fmt: skip
    return None


def mutate_weights(genome: Genome, rng, sigma: float, clip: float = 10.0) -> Genome:
    """sigma * N(0, 1) on every enabled weight, clipped to [-clip, clip]."""
    noise = rng.normal(0.0, sigma, len(genome.weight)) * genome.enabled
    return genome.with_links(weight=np.clip(genome.weight + noise, -clip, clip))


def crossover(a: Genome, fitness_a: float, b: Genome, fitness_b: float, rng) -> Genome:
    """NEAT multipoint crossover aligned by markers (notes §3.7).

    Matching genes come from either parent at 50/50 (disabled with
    probability 0.75 if disabled in either); disjoint and excess genes only
    from the fitter parent (a tie: the one with fewer genes). A gene that
    repeats a connection already in the child is skipped.
    """
    if fitness_b > fitness_a or (
        fitness_b == fitness_a and len(b.link_key) < len(a.link_key)
    ):
        a, b = b, a  # a is the fitter parent
    in_b = {int(k): i for i, k in enumerate(b.link_key.tolist())}
    rows, taken = [], set()
    for i, key in enumerate(a.link_key.tolist()):
        j = in_b.get(key)
        parent, idx = (a, i) if j is None or rng.random() < 0.5 else (b, j)
        enabled = bool(parent.enabled[idx])
        if j is not None and not (a.enabled[i] and b.enabled[j]):
            enabled = rng.random() >= 0.75
        pair = (int(parent.src[idx]), int(parent.dst[idx]))
        if pair in taken:
            continue
        taken.add(pair)
        rows.append((key, *pair, float(parent.weight[idx]), enabled,
                     bool(parent.recurrent[idx])))  # fmt: skip
    cols = list(zip(*rows, strict=True)) if rows else [[]] * 6
    used = set(cols[1]) | set(cols[2])
    kinds = dict(zip(a.node_key.tolist(), a.node_kind.tolist(), strict=True))
    kinds |= dict(zip(b.node_key.tolist(), b.node_kind.tolist(), strict=True))
    nodes = sorted(k for k, kind in kinds.items() if kind != HIDDEN or k in used)
    return Genome(
        np.array(nodes, np.int64),
        np.array([kinds[k] for k in nodes], np.int8),
        **_sorted_links(*cols),
    )


def distance(a: Genome, b: Genome, c1: float = 0.5, c2: float = 1.5,
             c3: float = 0.4, weight_term: str = "sum") -> float:  # fmt: skip
    """Genotypic distance, eq. 7.1: c1 E/N + c2 D/N + c3 W.

    N is the larger genome's link count; E the excess genes (past the end
    of the other list), D the disjoint ones; W the sum (the code) or mean
    (the thesis) of |w_a - w_b| over matching genes enabled in both.
    """
    n = max(len(a.link_key), len(b.link_key))
    if n == 0:
        return 0.0
    excess, disjoint, w_sum, w_count = _align(
        a.link_key, a.weight, a.enabled, b.link_key, b.weight, b.enabled
    )
    w = w_sum if weight_term != "mean" else (w_sum / w_count if w_count else 0.0)
    return c1 * excess / n + c2 * disjoint / n + c3 * w


@numba.njit(cache=True)
def _align(ka, wa, ea, kb, wb, eb):
    """Walk two sorted marker lists: (excess, disjoint, sum |dw|, matches)."""
    i = j = 0
    disjoint = 0
    w_sum = 0.0
    w_count = 0
    while i < ka.shape[0] and j < kb.shape[0]:
        if ka[i] == kb[j]:
            if ea[i] and eb[j]:
                w_sum += abs(wa[i] - wb[j])
                w_count += 1
            i += 1
            j += 1
        elif ka[i] < kb[j]:
            disjoint += 1
            i += 1
        else:
            disjoint += 1
            j += 1
    excess = (ka.shape[0] - i) + (kb.shape[0] - j)
    return excess, disjoint, w_sum, w_count


def encode(genome: Genome) -> np.ndarray:
    """The genome as one float64 array: counts, then every gene column."""
    g = genome
    return np.concatenate([
        [len(g.node_key), len(g.link_key)], g.node_key, g.node_kind, g.link_key,
        g.src, g.dst, g.weight, g.enabled, g.recurrent,
    ]).astype(np.float64)  # fmt: skip


def decode(values: np.ndarray) -> Genome:
    """Inverse of `encode`; raises ValueError on a malformed array."""
    v = np.asarray(values, np.float64)
    if len(v) < 2:
        raise ValueError("not an encoded NEAT genome (too short)")
    n, m = int(v[0]), int(v[1])
    if n < 0 or m < 0 or len(v) != 2 + 2 * n + 6 * m:
        raise ValueError(
            f"not an encoded NEAT genome: {len(v)} values for {n} nodes and {m} links"
        )
    parts = np.split(v[2:], np.cumsum([n, n, m, m, m, m, m]))
    ints = [p.astype(np.int64) for p in parts]
    return Genome(
        ints[0], parts[1].astype(np.int8), ints[2], ints[3], ints[4],
        parts[5].copy(), parts[6] != 0, parts[7] != 0,
    )  # fmt: skip


def to_networkx(genome: Genome):
    """The genome as a `networkx.DiGraph` (nodes: markers with kind and a
    readable ⟨robot, counter⟩ label; edges: weight, enabled, recurrent)."""
    import networkx as nx

    names = {BIAS: "bias", INPUT: "input", OUTPUT: "output", HIDDEN: "hidden"}
    graph = nx.DiGraph()
    for key, kind in zip(
        genome.node_key.tolist(), genome.node_kind.tolist(), strict=True
    ):
        c, r = marker_parts(key)
        graph.add_node(key, kind=names[kind], label=f"<{r},{c}>")
    for i, key in enumerate(genome.link_key.tolist()):
        c, r = marker_parts(key)
        graph.add_edge(
            int(genome.src[i]), int(genome.dst[i]), marker=f"<{r},{c}>",
            weight=float(genome.weight[i]), enabled=bool(genome.enabled[i]),
            recurrent=bool(genome.recurrent[i]),
        )  # fmt: skip
    return graph
