"""Checks that span components: does the assembled scenario fit at all?

Each component validates its own parameters; these checks look at the
assembly, so that `swarmkit validate` refuses what could never run instead
of a run failing at step 0 (or a machine swapping to death):

- memory: the world's arrays per robot, plus what each component declares
  through `Component.memory_estimate`, against this machine's memory;
- space: robot bodies (and items) against the world's placement area
  (`World.placement_area`): random placement fills about half of an area;
- genomes: the controller's genome family (`Controller.genome_family`)
  against what the strategy accepts (`Strategy.genome_families`).

Errors name the file and the key (`robot.count`, `robot.radius`).
"""

from __future__ import annotations

import math
import os

import numpy as np

from .errors import ScenarioError

#: random sequential placement of discs jams near 55 % of an area
PLACEMENT_FILL = 0.5
#: refuse runs whose estimate exceeds this share of the machine's memory
MEMORY_SHARE = 0.8


def physical_memory() -> int | None:
    """This machine's memory in bytes (None if unknown)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _gib(n: float) -> str:
    return f"{n / 2**30:,.1f} GiB" if n >= 2**30 else f"{n / 2**20:,.0f} MiB"


def world_bytes(n_robots: int, rays: int, items: int) -> int:
    """The engine's and world's arrays: poses, commands, ray hits per layer,
    controller inputs, items."""
    return n_robots * (120 + 130 * rays) + items * 48


def memory_estimate(setup, registry) -> tuple[int, dict[str, int]]:
    """(total bytes, parts by what) for a validated `Setup`."""
    body = setup.robot.params
    n = int(body.count)
    items = getattr(getattr(setup.world.params, "items", None), "count", 0)
    parts = {"world arrays": world_bytes(n, int(body.rays), int(items))}
    for role, spec in component_specs(setup):
        cls = registry.get(spec.kind, spec.type).cls
        est = int(cls.memory_estimate(spec.params, n) or 0)
        if est:
            parts[f"{role} '{spec.type}'"] = est
    return sum(parts.values()), parts


def component_specs(setup):
    from .params import ComponentSpec

    def walk(role, value):
        if isinstance(value, ComponentSpec):
            yield role, value
            params = value.params
            for name in getattr(type(params), "__attrs_attrs__", ()):
                yield from walk(f"{role}.{name.name}", getattr(params, name.name))
        elif isinstance(value, tuple):
            for i, v in enumerate(value):
                yield from walk(f"{role}[{i}]", v)

    for field in type(setup).__attrs_attrs__:
        yield from walk(field.name, getattr(setup, field.name))


def check_feasible(setup, source: str, registry) -> None:
    """Raise ScenarioError if the assembled scenario cannot run here."""
    _check_genomes(setup, source, registry)
    _check_memory(setup, source, registry)
    _check_space(setup, source, registry)


#: what each genome family is, for messages
FAMILIES = {
    "vector": "fixed-length weight vectors",
    "neat": "NEAT genomes (nodes and links that grow)",
}


def _check_genomes(setup, source, registry) -> None:
    controller = registry.get("controller", setup.controller.type).cls
    strategy = registry.get("strategy", setup.evolution.type).cls
    family = controller.genome_family
    accepted = strategy.genome_families
    if family in accepted:
        return
    fits = sorted(
        name for name in registry.names("controller")
        if registry.get("controller", name).cls.genome_family in accepted
    )  # fmt: skip
    needs = " or ".join(FAMILIES.get(f, repr(f)) for f in sorted(accepted))
    raise ScenarioError(
        source,
        "controller.type",
        f"controller '{controller.name}' makes {FAMILIES.get(family, repr(family))}; "
        f"strategy '{strategy.name}' ([evolution]) needs {needs}. Choose a "
        f"controller that makes them ({', '.join(fits) or 'none installed'}), or "
        f"another strategy.",
    )


def _check_memory(setup, source, registry) -> None:
    total, parts = memory_estimate(setup, registry)
    limit = physical_memory()
    if limit is None or total <= MEMORY_SHARE * limit:
        return
    detail = ", ".join(f"{k} {_gib(v)}" for k, v in parts.items())
    raise ScenarioError(
        source,
        "robot.count",
        f"{setup.robot.params.count} robots need about {_gib(total)} of memory "
        f"({detail}); this machine has {_gib(limit)}. Use fewer robots.",
    )


def _check_space(setup, source, registry) -> None:
    body = setup.robot.params
    cls = registry.get("world", setup.world.type).cls
    world = cls(setup.world.params, np.random.default_rng(0))
    radius, n = float(body.radius), int(body.count)
    area = world.placement_area(radius)
    if area is None:
        return  # the world does not say: placement will tell
    if area <= 0:
        raise ScenarioError(
            source,
            "robot.radius",
            f"a body of radius {radius:g} px does not fit in the "
            f"{setup.world.type} (no room left for its centre once the walls "
            f"and margin are kept clear). Use a smaller body or a larger arena.",
        )
    robots = n * math.pi * radius**2
    items = getattr(setup.world.params, "items", None)
    item_area = 0.0
    if items is not None and items.count:
        clearance = max(items.radius, items.footprint)
        item_area = items.count * math.pi * clearance**2
    if robots + item_area > PLACEMENT_FILL * area:
        room = max(0, int((PLACEMENT_FILL * area - item_area) / (math.pi * radius**2)))
        with_items = f" and {items.count} items" if item_area else ""
        raise ScenarioError(
            source,
            "robot.count",
            f"{n} robots of radius {radius:g} px{with_items} cover "
            f"{100 * (robots + item_area) / area:.0f} % of the arena's free area "
            f"({area:,.0f} px²); random placement fills about half of an area, so "
            f"at most about {room} robots fit. Use fewer or smaller robots, or a "
            f"larger arena.",
        )
