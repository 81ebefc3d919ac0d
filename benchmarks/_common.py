"""Helpers the benchmark scripts share (imported from their own folder)."""

from __future__ import annotations


def one_condition(path) -> dict:
    """Overrides that fix every sweep axis of a scenario to the scenario's own
    value, so `swarmkit.run` runs that one condition (it refuses open axes)."""
    from swarmkit.scenario import load_scenario

    sc = load_scenario(path)
    resolved = sc.to_dict()
    out = {}
    for key in sc.sweep:
        node = resolved
        for part in key.split("."):
            node = node[part]
        out[key] = node
    return out
