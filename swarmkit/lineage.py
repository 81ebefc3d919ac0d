"""Birth records -> a networkx phylogeny.

Nodes are genome ids with attributes `robot` (creator), `birth_step`,
`fitness` (of its evaluation; NaN if it was never evaluated to the end, and
the mean if it was evaluated several times) and `parent_fitness` (what its
first parent's fitness was when it was selected; NaN for founders). Edges
go parent -> child. A genome's FAEA history (thesis Alg. 8.1) is the
`parent_fitness` of every genome on its line of first parents: `history`.
"""

from __future__ import annotations

import networkx as nx
import numpy as np


def build_phylogeny(lineage: dict, evaluations: dict) -> nx.DiGraph:
    """Build the DiGraph from the /lineage and /evaluations arrays."""
    graph = nx.DiGraph()
    ids = lineage["genome"]
    fitness = dict.fromkeys(ids.tolist(), float("nan"))
    if len(evaluations.get("genome", ())):
        uniq, inverse = np.unique(evaluations["genome"], return_inverse=True)
        sums = np.bincount(inverse, weights=evaluations["fitness"])
        counts = np.bincount(inverse)
        fitness.update(zip(uniq.tolist(), (sums / counts).tolist(), strict=True))
    parent_fitness = lineage.get("parent_fitness")
    if parent_fitness is None:  # files written before the column existed
        parent_fitness = np.full(len(ids), np.nan)
    graph.add_nodes_from(
        (
            gid,
            {"robot": r, "birth_step": s, "fitness": fitness[gid], "parent_fitness": p},
        )
        for gid, r, s, p in zip(
            ids.tolist(),
            lineage["robot"].tolist(),
            lineage["birth_step"].tolist(),
            parent_fitness.tolist(),
            strict=True,
        )
    )
    edges = lineage.get("edges")
    if edges is not None and len(edges):
        graph.add_edges_from(map(tuple, edges.tolist()))
    return graph


# -- helpers on a phylogeny (networkx.DiGraph, edges parent -> child) --------


def ancestors(graph: nx.DiGraph, genome: int) -> list[int]:
    """Every ancestor of `genome`, nearest first (by birth step, descending)."""
    found = nx.ancestors(graph, genome)
    return sorted(found, key=lambda g: graph.nodes[g]["birth_step"], reverse=True)


def descendants(graph: nx.DiGraph, genome: int) -> list[int]:
    """Every descendant of `genome`, in birth order."""
    found = nx.descendants(graph, genome)
    return sorted(found, key=lambda g: graph.nodes[g]["birth_step"])


def lineage(graph: nx.DiGraph, genome: int) -> list[int]:
    """The line of first parents from `genome` back to its founder."""
    line = [genome]
    while True:
        parents = list(graph.predecessors(line[-1]))
        if not parents:
            return line
        line.append(min(parents))  # first parent (one, for mEDEA)


def history(graph: nx.DiGraph, genome: int) -> list[float]:
    """The FAEA history of `genome`: its ancestors' fitness, oldest first.

    Each child's history is its parent's plus the parent's fitness at
    selection (thesis Alg. 8.1), so it is the `parent_fitness` of every
    genome on the line of first parents, the founder excluded.
    """
    line = lineage(graph, genome)[::-1]
    return [float(graph.nodes[g]["parent_fitness"]) for g in line[1:]]


def founders(graph: nx.DiGraph) -> list[int]:
    """Genomes without parents."""
    return [g for g in graph if graph.in_degree(g) == 0]


def prune_to(graph: nx.DiGraph, genomes) -> nx.DiGraph:
    """The subgraph of `genomes` and all their ancestors (e.g. the survivors')."""
    keep = set(genomes)
    for g in list(keep):
        keep |= nx.ancestors(graph, g)
    return graph.subgraph(keep).copy()


def mrca(graph: nx.DiGraph, genomes) -> int | None:
    """Most recent common ancestor of `genomes` (one of them if it is an
    ancestor of all the others); None if they share none."""
    genomes = list(genomes)
    if not genomes:
        return None
    common = set(nx.ancestors(graph, genomes[0])) | {genomes[0]}
    for g in genomes[1:]:
        common &= set(nx.ancestors(graph, g)) | {g}
        if not common:
            return None
    return max(common, key=lambda g: graph.nodes[g]["birth_step"])


def founder_lineages(graph: nx.DiGraph) -> dict[int, int]:
    """The founder of every genome along its line of first parents."""
    root: dict[int, int] = {}
    for g in sorted(graph, key=lambda g: graph.nodes[g]["birth_step"]):
        parents = list(graph.predecessors(g))
        root[g] = root[min(parents)] if parents else g
    return root


def surviving_lineages(graph: nx.DiGraph, times) -> list[int]:
    """Number of founder lineages alive at each of `times` (steps).

    A genome is alive from its birth until its robot's next genome is born;
    lineages follow first parents.
    """
    root = founder_lineages(graph)
    by_robot: dict[int, list[tuple[int, int]]] = {}
    for g, data in graph.nodes(data=True):
        by_robot.setdefault(data["robot"], []).append((data["birth_step"], g))
    for births in by_robot.values():
        births.sort()
    out = []
    for t in times:
        alive = set()
        for births in by_robot.values():
            current = None
            for step, g in births:
                if step > t:
                    break
                current = g
            if current is not None:
                alive.add(root[current])
        out.append(len(alive))
    return out


def depth(graph: nx.DiGraph) -> int:
    """Generations in the longest line of descent (founders alone: 0)."""
    return nx.dag_longest_path_length(graph) if graph.number_of_nodes() else 0


EXPORT_FORMATS = (".graphml", ".gexf", ".json")


def export(graph: nx.DiGraph, path) -> None:
    """Write the graph as GraphML, GEXF or node-link JSON, by file suffix."""
    import json
    import math
    from pathlib import Path

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in EXPORT_FORMATS:
        raise ValueError(
            f"{path}: unknown export format {suffix!r}; use one of "
            f"{', '.join(EXPORT_FORMATS)}"
        )
    if suffix == ".graphml":
        nx.write_graphml(graph, path)
    elif suffix == ".gexf":
        nx.write_gexf(graph, path)
    else:
        data = nx.node_link_data(graph, edges="edges")
        for item in [*data["nodes"], *data["edges"]]:  # JSON has no NaN: null
            for key, value in item.items():
                if isinstance(value, float) and not math.isfinite(value):
                    item[key] = None
        path.write_text(json.dumps(data, allow_nan=False))


def plot_tree(graph: nx.DiGraph, path, title: str = "") -> None:
    """Draw the tree: x = birth step, y = robot, colour = fitness (matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    nodes = list(graph)
    x = np.array([graph.nodes[g]["birth_step"] for g in nodes], float)
    y = np.array([graph.nodes[g]["robot"] for g in nodes], float)
    f = np.array([graph.nodes[g]["fitness"] for g in nodes], float)
    index = {g: i for i, g in enumerate(nodes)}
    segments = [
        ((x[index[a]], y[index[a]]), (x[index[b]], y[index[b]])) for a, b in graph.edges
    ]
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(9, 5))
    ax.add_collection(
        LineCollection(segments, colors="0.6", linewidths=0.4, label="parent → child")
    )
    known = ~np.isnan(f)
    if (~known).any():
        ax.scatter(x[~known], y[~known], s=6, c="0.8",
                   label="not evaluated (still running at the end)")  # fmt: skip
    dots = ax.scatter(x[known], y[known], s=8, c=f[known], cmap="viridis",
                      label="genome (colour: its fitness)")  # fmt: skip
    fig.colorbar(dots, ax=ax, label="fitness of the genome's evaluation")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("birth step (steps)")
    ax.set_ylabel("robot that created the genome")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3,
              frameon=False)  # fmt: skip
    ax.set_title(title, fontsize=9)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
