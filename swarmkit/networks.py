"""Evolved networks: a stored genome as a graph, and where to draw its nodes.

One home for what `swarmkit network`, the network figure and the browser
viewer share: `genome_graph(run, genome_id)` asks the run's controller
(an *installed* plugin, never code the run file names) to describe a
stored genome as a `networkx.DiGraph`, and `layout(graph)` places its
nodes in columns: bias and inputs on the left, outputs on the right,
hidden neurons between them by their depth along feed-forward links.
"""

from __future__ import annotations

import networkx as nx

from .errors import SwarmkitError


class NoNetwork(SwarmkitError):
    """A genome cannot be shown as a network (unknown id, or a controller
    that does not describe its genomes as networks)."""


def genome_graph(run, genome_id: int, registry=None) -> nx.DiGraph:
    """The network of genome `genome_id` of `run` (a `RunData`).

    :param registry: the plugin registry to find the controller in
        (default: the installed plugins).
    :raises NoNetwork: with a one-paragraph reason.
    """
    try:
        values = run.genome(genome_id)
    except KeyError as exc:
        raise NoNetwork(exc.args[0]) from None
    ctype = str(run.scenario.get("controller", {}).get("type", ""))
    if registry is None:
        from .plugins import build_registry, make_manager

        registry = build_registry(make_manager())
    try:
        cls = registry.get("controller", ctype).cls
    except KeyError as exc:
        named = run.scenario.get("scenario", {}).get("plugins", [])
        hint = (
            f" The run names plugin modules {named} in scenario.plugins; swarmkit "
            f"never imports code a run file names: install that plugin as a "
            f"package (a swarmkit.plugins entry point) to draw its genomes."
            if named
            else ""
        )
        raise NoNetwork(f"{run.path}: {exc.args[0]}{hint}") from None
    try:
        return cls.genome_graph(values, **_context(cls, run))
    except (NotImplementedError, ValueError) as exc:
        raise NoNetwork(f"{run.path}: genome {genome_id}: {exc}") from None


def _context(cls, run) -> dict:
    """What a controller's `genome_graph` may take besides the values: the
    run's input/output labels and the controller's parameters."""
    import inspect

    accepted = inspect.signature(cls.genome_graph).parameters
    context = {}
    if "inputs" in accepted or "outputs" in accepted:
        context["inputs"], context["outputs"] = run.io_labels()
    if "params" in accepted:
        table = dict(run.scenario.get("controller", {}))
        table.pop("type", None)
        try:
            context["params"] = cls.Params(**table)
        except (TypeError, ValueError):
            context["params"] = None  # nested or odd values: the defaults
    return {k: v for k, v in context.items() if k in accepted}


def layout(graph: nx.DiGraph) -> dict:
    """Node -> (column, row): columns from 0 (inputs) to the output column,
    rows centred on 0 within each column."""
    kinds = nx.get_node_attributes(graph, "kind")
    ff = nx.DiGraph(
        (a, b) for a, b, d in graph.edges(data=True)
        if d.get("enabled", True) and not d.get("recurrent", False)
    )  # fmt: skip
    ff.add_nodes_from(graph)
    depth = {n: 0 for n in graph if kinds.get(n) in ("bias", "input")}
    if nx.is_directed_acyclic_graph(ff):
        for n in nx.topological_sort(ff):
            preds = [depth[p] for p in ff.predecessors(n) if p in depth]
            if n not in depth:
                depth[n] = 1 + max(preds, default=0)
    hidden = [d for n, d in depth.items() if kinds.get(n) == "hidden"]
    last = max(hidden, default=0) + 1
    columns: dict[float, list] = {}
    for n in graph:
        x = last if kinds.get(n) == "output" else depth.get(n, last / 2)
        columns.setdefault(x, []).append(n)
    pos = {}
    for x, nodes in columns.items():
        for i, n in enumerate(nodes):  # the graph's order: sensors as wired
            pos[n] = (float(x), i - (len(nodes) - 1) / 2)
    return pos


def as_json(graph: nx.DiGraph) -> dict:
    """The graph with its layout as plain JSON (for the viewer)."""
    pos = layout(graph)
    nodes = [
        {
            "id": str(n),
            "kind": str(d.get("kind", "hidden")),
            "label": str(d.get("label", n)),
            "x": pos[n][0],
            "y": pos[n][1],
        }
        for n, d in graph.nodes(data=True)
    ]
    edges = [
        {
            "source": str(a),
            "target": str(b),
            "weight": float(d.get("weight", 1.0)),
            "enabled": bool(d.get("enabled", True)),
            "recurrent": bool(d.get("recurrent", False)),
        }
        for a, b, d in graph.edges(data=True)
    ]
    return {"nodes": nodes, "edges": edges}
