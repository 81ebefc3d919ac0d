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

from swarmkit import draws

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


def is_recurrent(genome: Genome, src: int, dst: int) -> bool:
    """A link src -> dst is recurrent when it closes a cycle, is a self-loop
    or leaves an output node (notes §3.7)."""
    g = genome
    return _is_recurrent(g.node_key, g.node_kind, g.src, g.dst, g.enabled, src, dst)


@numba.njit(cache=True)
def _is_recurrent(node_key, node_kind, src, dst, enabled, s, d):
    """`is_recurrent` on a genome's arrays."""
    if s == d or _kind_of(node_key, node_kind, s) == OUTPUT:
        return True
    return _reaches(src, dst, enabled, d, s)


@numba.njit(cache=True)
def _reaches(src, dst, enabled, start, goal):
    """Whether `goal` can be reached from `start` along enabled links."""
    seen = np.empty(src.shape[0] + 1, np.int64)  # a stack, then the seen
    seen[0] = start
    n_seen, top = 1, 0
    while top < n_seen:  # seen[top:n_seen] are still to visit
        node = seen[top]
        top += 1
        if node == goal:
            return True
        for i in range(src.shape[0]):
            if enabled[i] and src[i] == node:
                new = True
                for j in range(n_seen):
                    if seen[j] == dst[i]:
                        new = False
                        break
                if new:
                    seen[n_seen] = dst[i]
                    n_seen += 1
    return False


def add_node(genome: Genome, rng, new_node: NewMarker, new_link: NewMarker,
             tries: int = 20, src=None) -> Genome | None:  # fmt: skip
    """Split a random enabled link not leaving the bias (Alg. 7.2).

    The link is disabled; in -> new gets weight 1, new -> out the old
    weight; the first new link inherits the recurrent flag. `src`:
    `swarmkit.draws.source(rng)`, when the caller keeps one.
    """
    del tries  # every candidate qualifies: no retry needed
    g = genome
    pick = _pick_split(g.enabled, g.src, g.node_key, g.node_kind,
                       draws.source(rng) if src is None else src)  # fmt: skip
    if pick < 0:
        return None
    node = new_node()
    k1, k2 = new_link(), new_link()
    made = _split(g.node_key, g.node_kind, g.link_key, g.src, g.dst, g.weight,
                  g.enabled, g.recurrent, pick, node, k1, k2)  # fmt: skip
    if made is None:
        return None  # a marker collision (unsynchronised clocks): no innovation
    return Genome(*made)


@numba.njit(cache=True)
def _pick_split(enabled, src, node_key, node_kind, draw_src):
    """The link `add_node` splits: one of the enabled links not leaving a
    bias node, drawn as `rng.integers(count)`; -1 if there is none."""
    candidates = np.empty(src.shape[0], np.int64)
    k = 0
    for i in range(src.shape[0]):
        if enabled[i] and _kind_of(node_key, node_kind, src[i]) != BIAS:
            candidates[k] = i
            k += 1
    if k == 0:
        return -1
    return candidates[draws.integers(draw_src, 0, k)]


@numba.njit(cache=True)
def _kind_of(node_key, node_kind, key):
    """The kind of node `key` (node_key sorted), -1 if it has none."""
    at = np.searchsorted(node_key, key)
    if at < node_key.shape[0] and node_key[at] == key:
        return node_kind[at]
    return -1


@numba.njit(cache=True)
def _contains(sorted_keys, key):
    """Whether `key` is in the sorted array."""
    i = np.searchsorted(sorted_keys, key)
    return i < sorted_keys.shape[0] and sorted_keys[i] == key


@numba.njit(cache=True)
def _split(node_key, node_kind, link_key, src, dst, weight, enabled, recurrent,
           pick, node, k1, k2):  # fmt: skip
    """`add_node`'s genome arrays, or None when a new marker is taken."""
    if _contains(node_key, node) or _contains(link_key, k1) or _contains(link_key, k2):
        return None
    at = np.searchsorted(node_key, node, side="right")
    nodes = np.concatenate((node_key[:at], np.array([node]), node_key[at:]))
    kinds = np.concatenate(
        (node_kind[:at], np.array([HIDDEN], np.int8), node_kind[at:])
    )
    s, d = src[pick], dst[pick]
    on = enabled.copy()
    on[pick] = False
    links = _with_links(
        link_key, src, dst, weight, on, recurrent,
        np.array([k1, k2]), np.array([s, node]), np.array([node, d]),
        np.array([1.0, weight[pick]]), np.array([True, True]),
        np.array([recurrent[pick], False]),
    )  # fmt: skip
    return (nodes, kinds) + links


@numba.njit(cache=True)
def _with_links(link_key, src, dst, weight, enabled, recurrent,
                new_key, new_src, new_dst, new_weight, new_enabled,
                new_recurrent):  # fmt: skip
    """The link arrays with the new links added, sorted by marker (a stable
    sort: the order `_sorted_links` gives)."""
    keys = np.concatenate((link_key, new_key))
    order = np.argsort(keys, kind="mergesort")
    return (
        keys[order],
        np.concatenate((src, new_src))[order],
        np.concatenate((dst, new_dst))[order],
        np.concatenate((weight, new_weight))[order],
        np.concatenate((enabled, new_enabled))[order],
        np.concatenate((recurrent, new_recurrent))[order],
    )


def add_link(genome: Genome, rng, recurrent_probability: float,
             new_link: NewMarker, tries: int = 20,
             src=None) -> Genome | None:  # fmt: skip
    """Connect an unconnected pair; recurrent with `recurrent_probability`.

    Half of the recurrent attempts are self-loops. The target is never the
    bias or an input; the weight is uniform in (-1, 1). Up to `tries` draws.
    `src`: `swarmkit.draws.source(rng)`, when the caller keeps one.
    """
    g = genome
    want_recurrent = rng.random() < recurrent_probability
    found, s, d, weight = _find_link(
        g.node_key, g.node_kind, g.src, g.dst, g.enabled, want_recurrent, tries,
        draws.source(rng) if src is None else src,
    )  # fmt: skip
    if not found:
        return None
    key = new_link()
    if _contains(g.link_key, key):
        return None  # a marker collision (unsynchronised clocks): no innovation
    links = _with_links(
        g.link_key, g.src, g.dst, g.weight, g.enabled, g.recurrent,
        np.array([key]), np.array([s]), np.array([d]), np.array([weight]),
        np.array([True]), np.array([want_recurrent]),
    )  # fmt: skip
    return genome.with_links(**dict(zip(_LINK_FIELDS, links, strict=True)))


_LINK_FIELDS = ("link_key", "src", "dst", "weight", "enabled", "recurrent")


@numba.njit(cache=True)
def _find_link(node_key, node_kind, src, dst, enabled, want_recurrent, tries,
               draw_src):  # fmt: skip
    """`add_link`'s search, with the generator's draws in its order:
    (found, source, target, weight)."""
    targets = np.empty(node_key.shape[0], np.int64)
    n_targets = 0
    for i in range(node_key.shape[0]):
        if node_kind[i] >= OUTPUT:
            targets[n_targets] = node_key[i]
            n_targets += 1
    for _ in range(tries):
        if want_recurrent and draws.random(draw_src) < 0.5:
            s = d = targets[draws.integers(draw_src, 0, n_targets)]
        else:
            s = node_key[draws.integers(draw_src, 0, node_key.shape[0])]
            d = targets[draws.integers(draw_src, 0, n_targets)]
        taken = False
        for i in range(src.shape[0]):
            if src[i] == s and dst[i] == d:
                taken = True
                break
        if taken:
            continue
        if (
            _is_recurrent(node_key, node_kind, src, dst, enabled, s, d)
            != want_recurrent
        ):
            continue
        sign = -1.0 if draws.integers(draw_src, 0, 2) == 0 else 1.0  # rng.choice
        return True, s, d, sign * draws.random(draw_src)
    return False, 0, 0, 0.0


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
