"""Swarm state arrays and the world's bulk geometric queries.

`World` is the base class of every world component. An arena plugin
supplies its geometry — wall segments, the bounding box and a sampler of
candidate positions — and `World` does the rest with the kernels of
`swarmkit.geometry`: placement without overlap, one ray cast per step
against every layer, motion with collisions, robot-robot and robot-item
proximity, and item removal and respawn.

State is structure-of-arrays, first axis = robot (or item) index:

=================  ===========  ==============================================
`pos`              (N, 2)       robot centres, px
`heading`          (N,)         radians in [-pi, pi)
`command_speed`    (N,)         desired translational speed, px/step (actuator)
`command_turn`     (N,)         desired rotation, rad/step (actuator)
`speed`            (N,)         speed actually travelled in the last step
`collided`         (N,)         the last move was blocked (fully or partly)
`on_item`          (N,)         item whose footprint holds the robot's centre
                                after the last move, or -1
`ray_first_dist`   (N, R)       distance from the body edge to the first hit
                                over all layers, = ray_range when nothing is hit
`ray_first_layer`  (N, R)       int8 layer of that hit (0 walls, 1 robots,
                                2 items), -1 when nothing is hit
`ray_first_hit`    (N, R)       index of that wall / robot / item, or -1
`ray_dist`         (3, N, R)    per layer (walls, robots, items), the distance
                                to that layer's first hit (what a ray would
                                see through the other layers); filled only
                                after `keep_ray_layers()`, else (3, 0, R)
`ray_hit`          (3, N, R)    per layer, the index hit there, or -1 (same)
`item_pos`         (M, 2)       item centres, px
`item_active`      (M,)         the item is present (not waiting to respawn)
`item_colour`      (M,)         colour index of each item (i mod colours); an
                                item keeps its colour when it respawns
`robot_state`      dict         named (N,) arrays written by actuators, e.g.
                                "led" (the colour index a robot displays)
=================  ===========  ==============================================
"""

from __future__ import annotations

import math

import attrs
import numba
import numpy as np

from . import geometry as geo
from .components import Component
from .kernels import Kernel
from .params import at_least, param

LAYERS = ("walls", "robots", "items")
#: placement uniforms drawn ahead at a time (`World.placement_box`,
#: `World.placement_disc`): 2 MiB,
#: about 8,000 placements (a checkpoint saves the generator they came from).
#: A block's last uniforms, too few for a batch of candidates, are skipped.
UNIFORMS = 262_144
#: the most blocks of UNIFORMS drawn ahead: a world whose steps collect
#: more items than one block's reserve covers (at N = 100,000, about 150 a
#: step, each of which may take up to 2,016 uniforms) draws more blocks
#: ahead, so that compiled code need not leave the step to Python (32 MiB
#: at most, allocated when first drawn)
UNIFORM_BLOCKS = 16
#: batches of placement candidates in compiled code's scratch
PLACEMENT_DRAWS = 64


@attrs.frozen
class ItemLayer:
    """Parameters of a world's item layer (discs with a footprint)."""

    count: int = param(
        0, help="number of items (kept constant by respawn)", validator=at_least(0)
    )
    radius: float = param(
        5.0,
        help="radius of the solid disc",
        unit="px",
        validator=at_least(0, strict=True),
    )
    footprint: float = param(
        12.0,
        help="a robot whose centre is closer than this is on the item",
        unit="px",
        validator=at_least(0, strict=True),
    )
    colours: int = param(
        1,
        help="number of item colours; item i has colour i mod colours",
        validator=at_least(1),
    )
    respawn_delay: int = param(
        0,
        help="steps before a collected item reappears",
        unit="steps",
        validator=at_least(0),
    )
    solid: bool = param(
        True,
        help="robots collide with the disc (ch. 5/6); false: robots drive over "
        "items, which are still seen by rays (ch. 7 energy items)",
    )


class World(Component):
    """Base class of every world: state arrays plus bulk geometric queries.

    Subclasses implement `segments()`, `bounds()` and
    `sample_points(k, rng)`; their `Params` should include an `items`
    field of type `ItemLayer`. Optional: `placement_area(clearance)`
    (scenarios whose robots cannot fit are refused) and `placement_box()`
    or `placement_disc()` (when `sample_points` is uniform in a box or a
    disc, so that item respawn joins fused steps, `swarmkit.steps`).
    """

    kind = "world"
    max_placement_tries = 1000
    #: on a large grid, robots and items get the places drawn for them in
    #: the grid's order (`reset`); the engine turns it off for a run with a
    #: component whose `robots_by_index` is True
    numbers_in_grid_order = True
    #: the move and placement kernels' arguments (built at reset from
    #: arrays only ever updated in place) and the ray cast's per-step
    #: counts: rebuilt, not saved
    transient = frozenset(
        {
            "_move_head",
            "_move_tail",
            "_move_args",
            "_place_tail",
            "_near",
            "_near_d2",
            "_near_ids",
            "_large",
            "_renumbered",
            "_trig",
            "_near_fresh",
            "_no_recent",
            "_moved_once",
            "_uniform_region",
            "_uniforms",
            "_placed",
            "_draws",
            "_remove_args",
            "_per_item",
            "_cast_walls",
            # the wall index: built from the segments at set-up, never
            # changed (8 MiB at N = 100,000, saved in every checkpoint until
            # the seventeenth sitting)
            "_w_start",
            "_w_list",
        }
    )

    # -- what an arena plugin provides ------------------------------------
    def segments(self) -> np.ndarray:
        """Wall segments as an (S, 4) array of (x0, y0, x1, y1), px."""
        raise NotImplementedError

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box (xmin, ymin, xmax, ymax) of everything in the world."""
        raise NotImplementedError

    def sample_points(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """`k` uniform candidate positions inside the free region, (k, 2)."""
        raise NotImplementedError

    def placement_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lo, span) when `sample_points(k, rng)` is ``lo + rng.random((k,
        2)) * span`` (uniform in a box), else None (the default).

        A world with a box draws the uniforms of its placements during a
        run ahead of use, from its own generator in the same order, and
        places collected items in compiled code, so item collection can
        join fused steps (`swarmkit.steps`); its generator must then serve
        nothing else during the run.
        """
        return None

    def placement_disc(self) -> tuple[np.ndarray, float] | None:
        """(centre, radius) when `sample_points(k, rng)` is uniform in a
        disc, drawn as `swarmkit.geometry.disc_points` maps
        ``rng.random(2 * k)`` (the radius from the first k uniforms, the
        angle from the next k), else None (the default). As with
        `placement_box`, placement then joins fused steps."""
        return None

    def placement_area(self, clearance: float) -> float | None:
        """Area (px²) where the centre of a disc of radius `clearance` can go.

        Called on an instance built from the parameters only (before
        `setup`) when a scenario is checked: robots and items that cannot
        fit are refused there. None (the default) skips the check.
        """
        return None

    # -- set-up -----------------------------------------------------------
    def setup(self, n_robots: int, body) -> None:
        """Size the state arrays for `n_robots` robots of `body`."""
        self.n = n_robots
        self.radius = float(body.radius)
        self.n_rays = int(body.rays)
        self._ray_cos, self._ray_sin = geo.ray_directions(self.n_rays)
        self.ray_range = float(body.ray_range)
        self.max_speed = 0.0  # raised by actuators in their setup
        self.max_turn = 0.0  # rad/step, likewise
        items: ItemLayer = getattr(self.params, "items", ItemLayer())
        self.item_radius = float(items.radius)
        self.item_footprint = float(items.footprint)
        self.item_solid = bool(items.solid)
        self.item_respawn_delay = int(items.respawn_delay)
        self.pos = np.zeros((n_robots, 2))
        self.heading = np.zeros(n_robots)
        self.command_speed = np.zeros(n_robots)
        self.command_turn = np.zeros(n_robots)
        self.speed = np.zeros(n_robots)
        self.collided = np.zeros(n_robots, bool)
        self.on_item = np.full(n_robots, -1, np.int64)
        # per-layer rays are 3/4 of what the cast writes and no built-in
        # sensor reads them: a component that does asks (keep_ray_layers)
        self.ray_dist = np.zeros((3, 0, self.n_rays))
        self.ray_hit = np.zeros((3, 0, self.n_rays), np.int64)
        self.ray_first_dist = np.zeros((n_robots, self.n_rays))
        self.ray_first_layer = np.zeros((n_robots, self.n_rays), np.int8)
        self.ray_first_hit = np.full((n_robots, self.n_rays), -1, np.int64)
        self._seen_by = np.zeros(n_robots * self.n_rays, np.int64)
        self._seen = np.zeros(n_robots * self.n_rays, np.int64)
        self._n_seen = np.zeros(1, np.int64)  # an array: the fused pass counts
        #: per robot: the robots, items and walls the cast found within reach
        self._near = np.zeros((n_robots, 3), np.int64)
        #: and a squared distance no larger than the nearest of each (inf: none)
        self._near_d2 = np.full((n_robots, 3), np.inf)
        #: placement uniforms drawn ahead from `rng`, in blocks of UNIFORMS
        #: (worlds with a placement region): the next is `_uniforms[_u_next[0]]`,
        #: those drawn end at `_u_end[0]`, and `_uniforms[0]` starts a block;
        #: `_u_from` is `rng` as it was before drawing `_uniforms[0]`, so a
        #: checkpoint saves a generator, not the uniforms
        self._uniforms = np.zeros(UNIFORMS * UNIFORM_BLOCKS)
        self._u_next = np.full(1, UNIFORMS, np.int64)
        self._u_end = np.full(1, UNIFORMS, np.int64)
        self._u_from = np.random.Generator(type(self.rng.bit_generator)(0))
        self.item_pos = np.zeros((items.count, 2))
        self.item_active = np.zeros(items.count, bool)
        self.item_timer = np.zeros(items.count, np.int64)
        self.item_colours = int(items.colours)
        self.item_colour = np.arange(items.count, dtype=np.int64) % items.colours
        #: named per-robot arrays that actuators write and sensors and tasks
        #: read (e.g. "led", the colour index each robot displays)
        self.robot_state: dict[str, np.ndarray] = {}
        self._all = np.ones(n_robots, bool)
        #: the robot in each slot (its number in the run file and in what
        #: observers see) and each robot's slot: the same until the engine
        #: renumbers the robots (`swarmkit.renumbering`)
        self.robot_id = np.arange(n_robots, dtype=np.int64)
        self.robot_slot = np.arange(n_robots, dtype=np.int64)

    def reset(self) -> None:
        """Build the grid and wall index, place robots then items."""
        self._segments = np.ascontiguousarray(self.segments(), np.float64).reshape(
            -1, 4
        )
        reach = max(
            2 * self.radius + self.ray_range,
            self.radius + self.ray_range + self.item_radius,
            self.radius + self.item_footprint,
        )
        slack = 2 * max(self.max_speed, 1.0)
        self.cell = float(max(reach, 2 * self.radius + slack))
        xmin, ymin, xmax, ymax = self.bounds()
        self._x0, self._y0 = xmin - self.cell, ymin - self.cell
        self._gx = int(math.ceil((xmax - xmin) / self.cell)) + 2
        self._gy = int(math.ceil((ymax - ymin) / self.cell)) + 2
        if self._gx * self._gy >= np.iinfo(geo.INDEX).max:
            raise RuntimeError(
                f"the arena needs {self._gx} x {self._gy} grid cells of "
                f"{self.cell:g} px (a cell is as wide as a robot reaches with "
                f"its rays or moves in a step), more than the "
                f"{np.iinfo(geo.INDEX).max} a grid can index: make it smaller"
            )
        margin = self.radius + max(self.ray_range, slack)
        self._wall_margin = margin
        self._w_start, self._w_list = geo.wall_cells(
            self._segments, self._x0, self._y0, self.cell, self._gx, self._gy, margin
        )
        self._large = geo.large_grid(self._gx * self._gy)
        #: the engine renumbers the robots in grid order as they move
        #: (`robots_renumbered`)
        self._renumbered = False
        #: the cast's wall index: on a large grid over blocks of cells (a
        #: sixteenth of the size; every cast reads it), else the one above
        self._cast_walls = (
            geo.cast_wall_cells(self._segments, self._x0, self._y0, self.cell,
                                self._gx, self._gy, margin)
            if self._large
            else (self._w_start, self._w_list)
        )  # fmt: skip
        # the grids are filled in place every step, so the fused pass (which
        # holds these arrays) always sees the current ones
        cells = self._gx * self._gy + 1
        #: the first robots, items and walls near each robot, listed by the
        #: cast, which the move checks instead of the grid
        self._near_ids = np.zeros((self.n, geo.NEAR_COLUMNS), np.int64)
        #: (heading, cos, sin) per robot from its last turn: the next cast
        #: reuses them while the heading is that value (NaN: never yet)
        self._trig = np.full((self.n, 3), np.nan)
        self._r_start = np.zeros(cells, geo.INDEX)
        self._r_order = np.zeros(self.n, geo.INDEX)
        self._r_cells = np.zeros(self.n, geo.INDEX)
        #: [0] is True while the robot grid matches the positions
        self._r_fresh = np.zeros(1, np.bool_)
        #: [0] is True while the cast's `_near` counts match the positions
        #: (set by sensing, cleared by moves; not saved: a resumed run senses
        #: before it moves)
        self._near_fresh = np.zeros(1, np.bool_)
        #: [0]: the last move started from a fresh grid (not saved either)
        self._moved_once = np.zeros(1, np.bool_)
        self._no_recent = np.zeros(0, np.int64)  # placements: no robot placed since
        m = len(self.item_pos)
        self._i_start = np.zeros(cells, geo.INDEX)
        self._i_order = np.zeros(m, geo.INDEX)
        self._i_cells = np.zeros(m, geo.INDEX)
        self._move_head = (self.pos, self.heading, self.command_speed,
                           self.command_turn)  # fmt: skip
        self._move_tail = (
            self.radius, self._r_start, self._r_order, self.item_pos,
            self.item_active, self.item_radius if self.item_solid else 0.0,
            self.item_footprint, self._i_start, self._i_order, self._segments,
            self._w_start, self._w_list, *self._grid_args(), self.speed,
            self.collided, self.on_item, self._near, self._near_d2, self._near_ids,
            self._near_fresh, 2.0 * self.radius + self.ray_range,
            self.radius + self.ray_range + self.item_radius, self._trig,
            numba.get_num_threads() > 1,  # those of the run (a pool sets them)
            self._large,
        )  # fmt: skip
        # a grid one move old still finds every robot, `speed` farther out
        # (`_moved_once`); after the move neither grid nor near counts hold
        self._move_args = (self._r_fresh, self._near_fresh, self._moved_once,
                           *self._move_head, *self._move_tail)  # fmt: skip
        #: the placement region (`geometry.candidates`' kind and region),
        #: or None: placement from Python
        self._uniform_region = self._placement_region()
        self._placed = np.zeros(m, np.int64)  # placement scratch
        self._draws = np.zeros((PLACEMENT_DRAWS * self.placement_batch, 2))
        self._place_tail = (
            max(self.item_radius, self.item_footprint), self.pos, self._all,
            self.radius, self._r_start, self._r_order, self._no_recent,
            self.item_pos, self.item_active, self._i_start, self._i_order,
            self._segments, self._w_start, self._w_list, self._wall_margin,
            *self._grid_args(),
        )  # fmt: skip
        self._remove_args = None
        if self._uniform_region is not None:
            batches = len(range(0, self.max_placement_tries, self.placement_batch))
            self._remove_args = (
                self.item_respawn_delay, self.item_timer, self._uniforms,
                self._u_next, self._u_end, UNIFORMS, *self._uniform_region,
                self._draws, batches,
                self.placement_batch, self._placed, self.speed, self._moved_once,
                self._r_fresh, self._r_cells, self._i_cells, *self._place_tail,
            )  # fmt: skip
            #: uniforms one placed item may use at most
            self._per_item = batches * self.placement_batch * 2
        self.heading[:] = self.rng.uniform(-math.pi, math.pi, self.n)
        self._place_robots()
        self._robots_grid()
        large = self._large and self.numbers_in_grid_order
        if large:
            self._number_robots_in_grid_order()
        self._place_items()
        self._items_grid()
        if large:
            self._number_items_in_grid_order()

    # -- placement ----------------------------------------------------------
    placement_batch = 16

    def _free_point(self, clearance: float, robots: tuple, item_reach: float,
                    items: tuple):  # fmt: skip
        """A uniform free position: candidates come from `sample_points` in
        batches and the first whose disc of radius `clearance` overlaps no
        wall, no robot and no item to avoid is taken. At set-up `robots` and
        `items` are (head, next) cell lists of what is placed so far; during
        a run (mask, grid start, grid order, indices placed since the grid).
        Returns None after `max_placement_tries` candidates.
        """
        linked = len(robots) == 2
        for _ in range(0, self.max_placement_tries, self.placement_batch):
            candidates = np.ascontiguousarray(
                self.sample_points(self.placement_batch, self.rng), np.float64
            )
            walls = (self._segments, self._w_start, self._w_list, self._wall_margin)
            if linked:
                c = geo.first_free_linked(
                    candidates, clearance, self.pos, self.radius, *robots,
                    self.item_pos, item_reach, *items, *walls, *self._grid_args(),
                )  # fmt: skip
            else:
                c = geo.first_free_indexed(
                    candidates, clearance,
                    self.pos, robots[0], self.radius, *robots[1:],
                    self.item_pos, items[0], item_reach, *items[1:],
                    *walls, *self._grid_args(), 0.0,
                )  # fmt: skip
            if c >= 0:
                return candidates[c]
        return None

    def _cell_lists(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        return np.full(self._gx * self._gy, -1, np.int64), np.full(n, -1, np.int64)

    def _place_robots(self) -> None:
        robots, no_items = self._cell_lists(self.n), self._cell_lists(0)
        for i in range(self.n):
            p = self._free_point(self.radius, robots, 0.0, no_items)
            if p is None:
                raise RuntimeError(
                    f"could not place robot {i} after {self.max_placement_tries} "
                    f"tries: the arena is too crowded for {self.n} robots"
                )
            self.pos[i] = p
            geo.link(self.pos, i, *robots, *self._grid_args())
        self._robot_lists = robots  # for the items placed next

    def _number_robots_in_grid_order(self) -> None:
        """Give the placed positions to the robots in the grid's order.

        On a large grid, robots numbered at random are scattered over
        memory far larger than the cache, and each one's neighbours are
        read from far away; numbered along the grid, neighbours sit in
        nearby rows. The robots are alike at this point (headings and
        genomes are drawn independently of places), so this only chooses
        which robot gets which of the places drawn.
        """
        order = self._r_order.astype(np.int64)
        self.pos[:] = self.pos[order]
        self._robots_grid()
        robots = self._robot_lists
        robots[0][:] = -1
        for i in range(self.n):
            geo.link(self.pos, i, *robots, *self._grid_args())

    def _number_items_in_grid_order(self) -> None:
        """Likewise the items of each colour (colour c is items c, c + C,
        ...: each colour's places go to its items in grid order), when every
        item was placed."""
        if not self.item_active.all():
            return  # an item not placed is tried again by index
        cells = self._i_cells.astype(np.int64)
        for c in range(self.item_colours):
            mine = np.arange(c, len(self.item_pos), self.item_colours)
            self.item_pos[mine] = self.item_pos[
                mine[np.argsort(cells[mine], kind="stable")]
            ]
        self._items_grid()

    def _place_items(self) -> None:
        items = self._cell_lists(len(self.item_pos))
        for j in range(len(self.item_pos)):
            if self._place_item(j, self._robot_lists, items):
                geo.link(self.item_pos, j, *items, *self._grid_args())
        del self._robot_lists

    def _place_item(self, j: int, robots: tuple, items: tuple) -> bool:
        # Roborobo: neither the solid disc nor the footprint may overlap anything
        clearance = max(self.item_radius, self.item_footprint)
        p = self._free_point(clearance, robots, clearance, items)
        if p is None:
            return False  # tried again at the next step
        self.item_pos[j] = p
        self.item_active[j] = True
        return True

    def _placement_region(self) -> tuple[int, np.ndarray] | None:
        """(kind, region) for `geometry.candidates` from `placement_box`
        or `placement_disc`, or None when the world declares neither."""
        box = self.placement_box()
        if box is not None:
            lo, span = (np.asarray(b, np.float64).reshape(2) for b in box)
            return geo.REGION_BOX, np.concatenate([lo, span])
        disc = self.placement_disc()
        if disc is not None:
            centre = np.asarray(disc[0], np.float64).reshape(2)
            return geo.REGION_DISC, np.array([*centre, float(disc[1]), 0.0])
        return None

    def _replace_items(self, items) -> None:
        """Place `items` (inactive now) anew, during a run.

        Each item takes the first free candidate of the next batch of
        `sample_points`, batch after batch, as `_place_item` would; the
        batches are drawn one per item left (each item takes at least one,
        so the generator is never ahead of that order) and searched in one
        numba call.
        """
        items = np.asarray(items, np.int64)
        if len(items) == 0:
            return
        # robots moved since the grid was built: by one move, look that much
        # farther; else the grid is rebuilt
        slack = geo.placement_slack(self.speed, self._moved_once, self._r_fresh,
                                    self._r_cells, *self._place_tail)  # fmt: skip
        batch = self.placement_batch
        n_batches = len(range(0, self.max_placement_tries, batch))
        q = t = n_placed = 0
        if self._uniform_region is not None:  # the uniforms drawn ahead, in order
            if len(self._draws) < batch:
                self._draws = np.zeros((PLACEMENT_DRAWS * batch, 2))
            self._draw_ahead(len(items))
            while q < len(items):
                self._top_up()  # when the last are used up
                q, t, n_placed = geo.place_from_uniforms(
                    items, q, t, n_placed, self._uniforms[: self._u_end[0]],
                    self._u_next, UNIFORMS, *self._uniform_region, self._draws,
                    n_batches, batch, self._placed, slack, *self._place_tail,
                )  # fmt: skip
            return
        placed = np.empty(len(items), np.int64)
        while q < len(items):
            draws = [self.sample_points(batch, self.rng) for _ in range(len(items) - q)]
            draws = np.ascontiguousarray(
                draws[0] if len(draws) == 1 else np.concatenate(draws), np.float64
            )
            q, t, _, n_placed = geo.place_items(
                items, q, t, draws, 0, n_batches, batch, placed, n_placed,
                *self._place_tail, slack,
            )  # fmt: skip

    # -- renumbering (swarmkit.renumbering) ---------------------------------
    robot_rows = frozenset(
        {"pos", "heading", "command_speed", "command_turn", "speed", "collided",
         "on_item", "ray_first_dist", "ray_first_layer", "ray_first_hit",
         "robot_id", "_near", "_near_d2", "_trig"}
    )  # fmt: skip

    @property
    def large_grid(self) -> bool:
        """Whether the grid is too large for the cache (`geometry.large_grid`):
        the cast runs in grid order (or in index order, `robots_renumbered`)
        and reads the walls from blocks of cells, the move prefetches, and
        robots are numbered in grid order."""
        return self._large

    def robots_renumbered(self, renumbered: bool) -> None:
        """Whether the engine renumbers the robots in grid order as they
        move (`swarmkit.renumbering`), said before a run's steps. On a large
        grid the cast then visits the robots in index order, close to the
        grid's order, and reads each robot's rows in sequence; else through
        the grid's order."""
        if renumbered != self._renumbered:
            self._renumbered = renumbered
            self.kernel_epoch += 1  # the fused pass holds the cast's arguments

    def grid_order(self) -> np.ndarray:
        """The robots' slots in the order of the grid's cells (index order
        within a cell), from their current positions."""
        self._robots_grid()
        return self._r_order.astype(np.int64)

    def in_id_order(self, values: np.ndarray) -> np.ndarray:
        """Per-robot `values` (first axis = slot) with robot r in row r."""
        values = np.asarray(values)
        if len(values) != self.n or np.array_equal(self.robot_slot, np.arange(self.n)):
            return values
        return values[self.robot_slot]

    def renumber_robots(self, renumbering) -> None:
        """The robot arrays, `robot_state`, the robots hit by rays and the
        ids follow the new slots; the grid is rebuilt and the near lists
        (robot indices) wait for the next cast."""
        super().renumber_robots(renumbering)
        renumbering.rows(*self.robot_state.values())
        if self.ray_dist.shape[1]:  # (3, N, R): robots on the middle axis
            renumbering.rows(self.ray_dist.swapaxes(0, 1), self.ray_hit.swapaxes(0, 1))
            renumbering.values(self.ray_hit[1])
        robots = self.ray_first_layer == 1
        self.ray_first_hit[robots] = renumbering.rank[self.ray_first_hit[robots]]
        self.robot_slot[self.robot_id] = np.arange(self.n)
        self._near_fresh[0] = False
        self._robots_grid()

    # -- per-step queries --------------------------------------------------
    def _grid_args(self):
        return self._x0, self._y0, self.cell, self._gx, self._gy

    def _robots_grid(self):
        geo.fill_grid(self.pos, self._all, *self._grid_args(), self._r_start,
                      self._r_order, self._r_cells)  # fmt: skip
        self._r_fresh[0] = True

    def _items_grid(self):
        geo.fill_grid(self.item_pos, self.item_active, *self._grid_args(),
                      self._i_start, self._i_order, self._i_cells)  # fmt: skip

    def _items_moved(self, items) -> None:
        """The item grid after `items` were collected or placed anew."""
        geo.update_grid(self.item_pos, self.item_active,
                        np.asarray(items, np.int64), *self._grid_args(),
                        self._i_start, self._i_order, self._i_cells)  # fmt: skip

    def _cast_args(self) -> tuple:
        return (
            self.pos,
            self.heading,
            self.radius,
            self._ray_cos,
            self._ray_sin,
            self.ray_range,
            self._r_start,
            self._r_order,
            self.item_pos,
            self.item_radius,
            self._i_start,
            self._i_order,
            self._segments,
            *self._cast_walls,
            *self._grid_args(),
            self.ray_dist,
            self.ray_hit,
            self.ray_first_dist,
            self.ray_first_layer,
            self.ray_first_hit,
            self._seen_by,
            self._seen,
            self._near,
            self._near_d2,
            self._near_ids,
            self._trig,
            self._large,
            self._renumbered,
        )

    def _sense_args(self) -> tuple:
        return (self.pos, self._all, *self._grid_args(), self._r_start,
                self._r_order, self._r_cells, self._r_fresh, self._near_fresh,
                self._n_seen, self._cast_args())  # fmt: skip

    def sense(self) -> None:
        """Cast every robot's rays against every layer (fills `ray_*`)."""
        geo.sense(*self._sense_args())

    def keep_ray_layers(self) -> None:
        """Fill `ray_dist` and `ray_hit` (each layer's own first hit) in
        every cast from now on. A component that reads them calls this in
        its `setup`; without a call they stay empty, (3, 0, R), and the
        cast writes only the first hit of each ray."""
        if self.ray_dist.shape[1] == self.n and self.ray_hit.shape[1] == self.n:
            return
        self.ray_dist = np.full((3, self.n, self.n_rays), self.ray_range)
        self.ray_hit = np.full((3, self.n, self.n_rays), -1, np.int64)
        self.kernel_epoch += 1  # the fused pass holds the cast's arrays

    def kernel(self) -> Kernel | None:
        """`sense()` as the start of the fused pass (`swarmkit.kernels`):
        its `before` builds the robot grid and casts every robot's rays. A
        world that overrides `sense` gets None here (its `sense` then runs
        on its own) unless it overrides this method too.
        """
        if type(self).sense is not World.sense:
            return None
        # every robot's rays before the first robot's sensors: a robot's
        # kernels may read what it saw, and the cast is one tight loop
        return Kernel(before=geo.sense, before_args=self._sense_args())

    def ray_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(robots, robots they see): each ray whose first hit is a robot.

        Found by the ray cast of this step, so this costs nothing; a pair
        appears once per ray (twice if two rays of one robot hit the same).
        """
        n = self._n_seen[0]
        return self._seen_by[:n], self._seen[:n]

    def move(self, active: np.ndarray | None = None) -> None:
        """Apply `command_speed` / `command_turn` with collisions.

        Robots with `active[i]` False (default: all active) stand still.
        Also finds, for each robot, the item whose footprint holds its centre
        after the move (`on_item`, -1 if none).
        """
        mask = self._all if active is None else active
        geo.move_step(mask, *self._move_args)

    def move_kernel(self) -> Kernel | None:
        """`move(active)` as a whole-swarm kernel for fused steps
        (`swarmkit.steps`): ``function(active, *args)``. A world that
        overrides `move` gets None unless it overrides this too."""
        if type(self).move is not World.move:
            return None
        return Kernel(function=geo.move_step, args=self._move_args)

    def ray_contact_kernel(self) -> Kernel:
        """`ray_contacts()` as a kernel for fused steps: ``function(*args)``
        returns (senders, receivers) of the step's cast."""
        return Kernel(function=geo.ray_pairs,
                      args=(self._n_seen, self._seen_by, self._seen))  # fmt: skip

    def robot_pairs(self, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """All ordered pairs (i, j), i != j, with centres closer than `radius`."""
        if not self._r_fresh[0]:
            self._robots_grid()
        return geo.pairs_within(
            self.pos,
            self._all,
            self.pos,
            self._r_start,
            self._r_order,
            float(radius),
            True,
            *self._grid_args(),
        )

    def item_contacts(self, mask: np.ndarray | None = None):
        """(robots, items): robots whose centre is on an item's footprint.

        :param mask: robots to consider (default: all).
        :return: two int arrays; one item per robot (footprints never overlap).
        """
        return geo.masked_contacts(self.on_item, self._all if mask is None else mask)

    def removal_kernel(self) -> Kernel | None:
        """`remove_items` for compiled code (a task's step kernel):
        ``function(items, m, *args)`` removes ``items[:m]`` and returns
        True, or returns False having changed nothing when the uniforms
        drawn ahead might not suffice (Python then tops them up). None
        unless the world has a placement box or disc."""
        if self._remove_args is None:
            return None
        return Kernel(function=geo.remove_items, args=self._remove_args)

    def top_up(self) -> None:
        """Draw the next placement uniforms once the last are used, before
        compiled code may need them (fused steps call this before each
        call; a placement there that might run out is left to Python,
        which uses the last ones up first)."""
        if self._uniform_region is not None:
            self._top_up()

    def _top_up(self) -> None:
        # the blocks used up (the current one too, when fewer are left in it
        # than a batch takes) give way to as many drawn anew at the end: the
        # uniforms stay the generator's stream, cut into blocks as if each
        # were drawn when the last was used up
        u, end = int(self._u_next[0]), int(self._u_end[0])
        if UNIFORMS - u % UNIFORMS < 2 * self.placement_batch:
            u += UNIFORMS - u % UNIFORMS
        used = u // UNIFORMS * UNIFORMS
        if used == 0:
            return
        kept = end - used
        if kept > 0:
            self._uniforms[:kept] = self._uniforms[used:end]
            self._u_from.random(used)  # now before _uniforms[0]
        else:
            self._u_from.bit_generator.state = self.rng.bit_generator.state
        self._uniforms[max(kept, 0) : end] = self.rng.random(end - max(kept, 0))
        self._u_next[0] = u - used

    def _draw_ahead(self, m: int) -> None:
        """More blocks drawn ahead (up to UNIFORM_BLOCKS) when placing `m`
        items might use more uniforms than are drawn (what makes compiled
        code leave a step to Python): enough for twice that many."""
        self._top_up()  # the first block is the one in use
        left = self._batches_left()
        need = 2 * m * (self._per_item // (2 * self.placement_batch))
        end, room = int(self._u_end[0]), self._uniforms.shape[0]
        if left >= need // 2 or end >= room:
            return
        per_block = UNIFORMS // (2 * self.placement_batch)
        more = min(-(-(need - left) // per_block), (room - end) // UNIFORMS)
        self._uniforms[end : end + more * UNIFORMS] = self.rng.random(more * UNIFORMS)
        self._u_end[0] = end + more * UNIFORMS

    def _batches_left(self) -> int:
        """Batches of candidates the uniforms drawn ahead still hold."""
        u, end, b = int(self._u_next[0]), int(self._u_end[0]), 2 * self.placement_batch
        if u >= end:
            return 0
        in_block = (UNIFORMS - u % UNIFORMS) // b
        return in_block + (end - (u // UNIFORMS + 1) * UNIFORMS) // UNIFORMS * (
            UNIFORMS // b
        )

    def restore_state(self, state) -> None:
        """The saved state, then the placement uniforms drawn again from
        the generator they came from (`_u_from`, left as it was)."""
        super().restore_state(state)
        end = int(self._u_end[0])
        if self._uniform_region is not None and self._u_next[0] < end:
            again = np.random.Generator(type(self._u_from.bit_generator)(0))
            again.bit_generator.state = self._u_from.bit_generator.state
            self._uniforms[:end] = again.random(end)

    def remove_items(self, items: np.ndarray) -> None:
        """Collect `items`: they vanish and respawn after the delay."""
        if len(items) == 0:
            return
        self.item_active[items] = False
        self.item_timer[items] = self.item_respawn_delay
        if self.item_respawn_delay == 0:
            self._replace_items(items)
        self._items_moved(items)

    def respawn_items(self) -> None:
        """Count down waiting items; place those whose delay is over."""
        waiting = np.nonzero(~self.item_active)[0]
        if len(waiting) == 0:
            return
        due = []
        for j in waiting:
            if self.item_timer[j] > 0:
                self.item_timer[j] -= 1
            if self.item_timer[j] == 0:
                due.append(j)
        self._replace_items(due)
        self._items_moved(due)
