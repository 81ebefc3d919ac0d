"""What a frame of behaviour is: the static scene and one capture of the swarm.

The `recorder` observer writes these into the run file and the live viewer
shows them as a run goes on, robot r in row r however the engine numbers
the robots' slots (`swarmkit.renumbering`); both read the same public attributes of the
world and the strategy, so a third-party world or strategy is seen the same
way. A capture copies swarm-wide arrays once (no per-robot Python) and
never draws random numbers, so watching cannot change a run.
"""

from __future__ import annotations

import numpy as np


def scene_of(world) -> dict:
    """The parts of `world` that do not change during a run (for drawing)."""
    return {
        "segments": np.asarray(world.segments(), float).reshape(-1, 4),
        "item_colour": np.asarray(world.item_colour, np.int64),
        "bounds": np.asarray(world.bounds(), float),
        "robot_radius": float(world.radius),
        "rays": int(world.n_rays),
        "ray_range": float(world.ray_range),
        "item_radius": float(world.item_radius),
        "item_footprint": float(world.item_footprint),
        "item_colours": int(world.item_colours),
    }


def state_names(world, wanted=("*",)) -> list[str]:
    """The `world.robot_state` arrays to capture (`"*"`: all of them)."""
    names = sorted(world.robot_state) if "*" in wanted else list(wanted)
    return [k for k in names if k in world.robot_state]


def capture(run, states, *, poses=True, genomes=True, fitness=True, items=True):
    """One frame of `run` as a dict of fresh arrays (keys as in the
    recording: pose, genome, fitness, state.<name>, item_pos, item_active)."""
    world, frame = run.world, {}
    by_id = getattr(world, "in_id_order", np.asarray)  # row r: robot r
    if poses:
        pose = np.empty((world.n, 3), np.float32)
        pose[:, :2] = by_id(world.pos)
        pose[:, 2] = by_id(world.heading)
        frame["pose"] = pose
    if genomes:
        frame["genome"] = np.array(by_id(run.strategy.genome_ids), np.int64)
    current = run.strategy.current_fitness
    if fitness and current is not None:
        frame["fitness"] = np.array(by_id(current), np.float32)
    for key in states:
        frame[f"state.{key}"] = np.array(by_id(world.robot_state[key]))
    if items and len(world.item_pos):
        frame["item_pos"] = np.array(world.item_pos, np.float32)
        frame["item_active"] = np.array(world.item_active, np.bool_)
    return frame
