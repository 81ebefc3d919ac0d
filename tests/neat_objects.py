"""NEAT's structural mutations as the Python code swarmkit used before
they were compiled (`swarmkit_plugins.neat.add_node`, `add_link`). Kept as
the oracle the compiled ones are tested against: from the same genome,
generator and marker, the same new genome (or None), the same draws
taken and the same markers issued."""

from __future__ import annotations

import numpy as np

from swarmkit_plugins.neat import BIAS, HIDDEN, OUTPUT, Genome, _sorted_links


def _append(a, *values):
    return np.concatenate([a, np.array(values, a.dtype)])


def reaches(genome: Genome, start: int, goal: int) -> bool:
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
    kind = dict(zip(genome.node_key.tolist(), genome.node_kind.tolist(), strict=True))
    return src == dst or kind[src] == OUTPUT or reaches(genome, dst, src)


def add_node(genome: Genome, rng, new_node, new_link) -> Genome | None:
    bias = genome.node_key[genome.node_kind == BIAS]
    candidates = np.flatnonzero(genome.enabled & ~np.isin(genome.src, bias))
    if len(candidates) == 0:
        return None
    pick = int(candidates[rng.integers(len(candidates))])
    node = new_node()
    k1, k2 = new_link(), new_link()
    if node in genome.node_key or k1 in genome.link_key or k2 in genome.link_key:
        return None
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


def add_link(genome: Genome, rng, recurrent_probability, new_link, tries=20):
    keys, kinds = genome.node_key, genome.node_kind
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
            return None
        return genome.with_links(**_sorted_links(
            _append(genome.link_key, key), _append(genome.src, s),
            _append(genome.dst, d), _append(genome.weight, weight),
            _append(genome.enabled, True), _append(genome.recurrent, recurrent),
        ))  # fmt: skip
    return None
