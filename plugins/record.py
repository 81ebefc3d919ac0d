"""Recorded behaviour: what the swarm did, frame by frame, in the run file.

The `[record]` table configures it. Every `every` steps (by default the
run's length over `frames`, at least 10, so a run records about 200 frames
whatever its length) the recorder appends one frame to the run file's `/plugins/record`
group, through `run.output` like any observer's data:

- `step` (F,) int64: steps completed (frame 0 is the state after set-up);
- `pose` (F, N, 3) float32: x, y (px) and heading (rad) of every robot;
- `genome` (F, N) int64: the genome each robot runs;
- `fitness` (F, N) float32: each robot's fitness so far in its evaluation
  (the strategy's `current_fitness`; absent if the strategy has none);
- `state.<name>` (F, N): every named per-robot array the components publish
  in `world.robot_state` (the LED colour `led`, odNEAT's `energy`, a third
  party's arrays alike), floats as float32, integers and booleans in their
  own dtype;
- `item_pos` (F, M, 2) float32 and `item_active` (F, M) bool.

The static scene is written once, so a reader needs no plugin to draw a
run: `segments` (S, 4) wall segments, `item_colour` (M,), and the group's
attributes `world`, `bounds`, `robot_radius`, `rays`, `ray_range`,
`item_radius`, `item_footprint`, `item_colours`, `every`. One frame reads
the swarm-wide arrays once: no per-robot Python.
"""

from __future__ import annotations

import math
from typing import Literal

import attrs
import numpy as np

from swarmkit import Observer, at_least, hookimpl, param
from swarmkit.behaviour import capture, scene_of, state_names


def _every(instance, attribute, value):
    if value != "auto" and value < 0:
        from swarmkit.params import InvalidParam

        raise InvalidParam("every", f"must be 'auto' or an integer >= 0; got {value}")


@attrs.frozen
class RecordParams:
    """Parameters of the `recorder` (the `[record]` table)."""

    every: int | Literal["auto"] = param(
        "auto",
        help="steps between recorded frames; 0 records nothing; 'auto': the "
        "run's steps divided by `frames` (at least 10)",
        unit="steps",
        validator=_every,
    )
    frames: int = param(
        200, help="frames to record when every = 'auto'", validator=at_least(1)
    )
    poses: bool = param(True, help="record x, y and heading of every robot")
    genomes: bool = param(True, help="record the genome id each robot runs")
    fitness: bool = param(True, help="record each robot's current fitness")
    states: tuple[str, ...] = param(
        ("*",),
        help="named per-robot arrays of world.robot_state to record ('*': all)",
    )
    items: bool = param(True, help="record item positions and presence")


MIN_AUTO_EVERY = 10


class Recorder(Observer):
    """Records poses, genomes, fitness, per-robot states and items every K steps."""

    name = "recorder"
    robot_rows = frozenset()
    #: its frames come from `behaviour.capture`, in robot-id order
    follows_robot_ids = True
    Params = RecordParams
    # the run file's handles: declared again by swarmkit_run_start on resume
    transient = frozenset({"_group", "_series", "_states"})

    def interval(self, steps: int) -> int:
        """Steps between frames for a run of `steps` (0: no recording)."""
        p = self.params
        if p.every == "auto":  # at least 10: a frame costs a few arrays' copy
            return max(MIN_AUTO_EVERY, math.ceil(steps / p.frames))
        return int(p.every)

    @hookimpl
    def swarmkit_run_start(self, run):
        every = self.interval(run.steps)
        if every == 0 or run.output is None:
            return
        self._group = run.output.group("record")
        if run.resumed_from is None:
            self._scene(run, every)
        self._declare(run)
        if run.resumed_from is None:
            self._frame(run, 0)
        run.call_every(every, self._frame)

    def _scene(self, run, every: int) -> None:
        scene, g = scene_of(run.world), self._group
        g.write("segments", scene.pop("segments"), meaning="wall segments x0, y0, "
                "x1, y1", unit="px")  # fmt: skip
        g.write("item_colour", scene.pop("item_colour"),
                meaning="colour index of each item")  # fmt: skip
        g.attrs.update(
            world=run.scenario.setup.world.type,
            every=every,
            meaning="recorded behaviour: one frame every `every` steps",
            **scene,
        )

    def _declare(self, run) -> None:
        p, world, g = self.params, run.world, self._group
        n, m = world.n, len(world.item_pos)
        s = {
            "step": g.series("step", np.int64, meaning="steps completed", unit="steps")
        }
        if p.poses:
            s["pose"] = g.series(
                "pose",
                np.float32,
                (n, 3),
                meaning="x, y, heading of every robot",
                unit="px, px, rad",
            )
        if p.genomes:
            s["genome"] = g.series(
                "genome", np.int64, (n,), meaning="genome each robot runs"
            )
        if p.fitness and run.strategy.current_fitness is not None:
            s["fitness"] = g.series(
                "fitness",
                np.float32,
                (n,),
                meaning="fitness so far in the current evaluation",
            )
        self._states = state_names(world, p.states)
        for key in self._states:
            arr = np.asarray(world.robot_state[key])
            # floats as float32, like poses: seven digits are plenty to see
            # a run by, and float64 doubled odNEAT's recordings
            dtype = np.float32 if arr.dtype.kind == "f" else arr.dtype
            s[f"state.{key}"] = g.series(
                f"state.{key}",
                dtype,
                arr.shape,
                meaning=f"world.robot_state['{key}']",
            )
        if p.items and m:
            s["item_pos"] = g.series(
                "item_pos", np.float32, (m, 2), meaning="item centres", unit="px"
            )
            s["item_active"] = g.series(
                "item_active", np.bool_, (m,), meaning="the item is present"
            )
        self._series = s

    def _frame(self, run, step: int) -> None:
        p, s = self.params, self._series
        s["step"].append(np.array([step], np.int64))
        frame = capture(run, self._states, poses=p.poses, genomes=p.genomes,
                        fitness="fitness" in s, items="item_pos" in s)  # fmt: skip
        for key, values in frame.items():
            s[key].append(values)


@hookimpl
def swarmkit_register_components():
    return [Recorder]
