"""Birth records -> a networkx phylogeny.

Nodes are genome ids with attributes `robot` (creator), `birth_step` and
`fitness` (of its evaluation; NaN if it was never evaluated to the end, and
the mean if it was evaluated several times). Edges go parent -> child.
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
    graph.add_nodes_from(
        (gid, {"robot": r, "birth_step": s, "fitness": fitness[gid]})
        for gid, r, s in zip(
            ids.tolist(),
            lineage["robot"].tolist(),
            lineage["birth_step"].tolist(),
            strict=True,
        )
    )
    edges = lineage.get("edges")
    if edges is not None and len(edges):
        graph.add_edges_from(map(tuple, edges.tolist()))
    return graph
