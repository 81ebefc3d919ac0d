"""The world's hot kernels: uniform grid, ray casting, motion, proximity.

All kernels are numba-compiled (`cache=True`) and make one pass per robot
over a uniform grid whose cells are at least as large as the longest
interaction (ray reach, collision, communication, item footprint), so every
query looks at the robot's cell and its 8 neighbours only. Walls are line
segments indexed once per cell; robots and items are discs.

Conventions: positions in px, headings in radians, rays evenly spaced from
the heading, measured from the body edge. A missing hit has distance
`ray_range` and id -1.
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np

from swarmkit.borrowed import borrow
from swarmkit.prefetch import prefetch

LAYER_WALLS, LAYER_ROBOTS, LAYER_ITEMS = 0, 1, 2
N_LAYERS = 3
#: The ray cast lists, per robot, what it found within reach: up to this
#: many robots, items and walls, in the columns of one (N, NEAR_COLUMNS)
#: table (robots first, then items, then walls). The move reads a robot's
#: lists instead of the grid when they are complete (its counts fit).
NEAR_ROBOTS, NEAR_ITEMS, NEAR_WALLS = 8, 8, 4
NEAR_COLUMNS = NEAR_ROBOTS + NEAR_ITEMS + NEAR_WALLS
#: The grids' integers (cell starts, orders, cells, the wall lists): 32
#: bits hold any grid that fits in memory, and at N = 100,000 the 2 M-cell
#: starts, streamed by every cast, are half the bytes they were as int64.
INDEX = np.int32


@numba.njit(cache=True)
def _cell(x, y, x0, y0, cs, gx, gy):
    cx = int((x - x0) / cs)
    cy = int((y - y0) / cs)
    cx = min(max(cx, 0), gx - 1)
    cy = min(max(cy, 0), gy - 1)
    return cx, cy


@numba.njit(cache=True)
def build_grid(points, mask, x0, y0, cs, gx, gy):
    """Counting sort of the masked points into cells: (start, order).

    The points of cell c are `order[start[c]:start[c + 1]]`, in index order.
    """
    start = np.empty(gx * gy + 1, INDEX)
    order = np.empty(points.shape[0], INDEX)
    cells = np.empty(points.shape[0], INDEX)
    m = fill_grid(points, mask, x0, y0, cs, gx, gy, start, order, cells)
    return start, order[:m]


@numba.njit(cache=True)
def fill_grid(points, mask, x0, y0, cs, gx, gy, start, order, cells):
    """`build_grid` into existing arrays (`start` gx*gy+1, `order` and
    `cells` as long as `points`); returns the number of masked points (the
    valid length of `order`)."""
    n = points.shape[0]
    n_cells = gx * gy
    # two passes over the cells, not three: at N = 100,000 the grid has
    # millions of cells and this loop is a large share of the step
    start[:n_cells] = 0
    total = 0
    for i in range(n):
        if mask[i]:
            cx, cy = _cell(points[i, 0], points[i, 1], x0, y0, cs, gx, gy)
            c = cy * gx + cx
            cells[i] = c
            start[c] += 1
            total += 1
        else:
            cells[i] = -1
    for c in range(1, n_cells):
        start[c] += start[c - 1]  # now the end of cell c
    # fill from the back so each cell keeps index order; each cell's end
    # moves down to its start
    for i in range(n - 1, -1, -1):
        c = cells[i]
        if c >= 0:
            start[c] -= 1
            order[start[c]] = i
    start[n_cells] = total
    return total


@numba.njit(cache=True)
def update_grid(points, mask, changed, x0, y0, cs, gx, gy, start, order, cells):
    """`fill_grid` after the points `changed` moved or changed mask.

    The arrays end as `fill_grid` would leave them (the same `start`,
    `order[:total]` and `cells`), each point moved from its old cell to its
    new one (a masked-out point is in a virtual last cell, past the end)
    when that shifts fewer entries than the rebuild touches: a collected
    item's move costs the cells between its two positions, a rebuild every
    cell. Returns the number of masked points.
    """
    n_cells = gx * gy
    cost = 0
    for q in range(changed.shape[0]):
        j = changed[q]
        old = cells[j] if cells[j] >= 0 else n_cells
        cost += abs(_grid_cell(points, mask, j, x0, y0, cs, gx, gy) - old)
    if cost > n_cells + points.shape[0]:
        if MERGE_SHARE * changed.shape[0] <= points.shape[0]:
            return _merge_moves(points, mask, changed, x0, y0, cs, gx, gy, start,
                                order, cells)  # fmt: skip
        return fill_grid(points, mask, x0, y0, cs, gx, gy, start, order, cells)
    for q in range(changed.shape[0]):
        j = changed[q]
        old = cells[j] if cells[j] >= 0 else n_cells
        new = _grid_cell(points, mask, j, x0, y0, cs, gx, gy)
        if new != old:
            _move_entry(j, old, new, n_cells, start, order)
        cells[j] = new if new < n_cells else -1
    return start[n_cells]


#: `update_grid` merges the moves of up to one point in this many (a
#: rebuild beyond): at N = 100,000 the item grid has 2 M cells, and a
#: rebuild (clearing and summing them all, then a scattered write per
#: item) cost 10-12 ms a step where the merge's passes run in order
MERGE_SHARE = 16


@numba.njit(cache=True)
def _merge_moves(points, mask, changed, x0, y0, cs, gx, gy, start, order, cells):
    """`update_grid` in passes: the moved points' entries out of `order`
    and in at their new places in one pass over it, and the cell starts
    shifted in one pass over the cells between the first and the last
    change (none where the moves so far cancel out). Returns the number
    of masked points."""
    n_cells = gx * gy
    n = points.shape[0]
    moved = np.unique(changed)  # in index order
    old = np.empty(moved.shape[0], np.int64)
    new = np.empty(moved.shape[0], np.int64)
    m = 0
    for q in range(moved.shape[0]):
        j = moved[q]
        a = cells[j] if cells[j] >= 0 else n_cells
        b = _grid_cell(points, mask, j, x0, y0, cs, gx, gy)
        if a != b:
            moved[m], old[m], new[m] = j, a, b
            m += 1
    total_old = start[n_cells]
    if m == 0:
        return total_old
    # where the entries leave: their places in the old order, ascending
    gone = np.empty(m, np.int64)
    n_gone = 0
    for q in range(m):
        if old[q] < n_cells:
            p = start[old[q]]
            while order[p] != moved[q]:
                p += 1
            gone[n_gone] = p
            n_gone += 1
    gone = np.sort(gone[:n_gone])
    # where they come in: by (cell, index), each before the first old
    # entry of its cell with a larger index (so cells keep index order)
    keys = np.empty(m, np.int64)
    n_in = 0
    for q in range(m):
        if new[q] < n_cells:
            keys[n_in] = new[q] * n + moved[q]
            n_in += 1
    keys = np.sort(keys[:n_in])
    at = np.empty(n_in, np.int64)
    for q in range(n_in):
        b, j = keys[q] // n, keys[q] % n
        p = start[b]
        while p < start[b + 1] and order[p] < j:
            p += 1
        at[q] = p
    total = total_old - n_gone + n_in
    _splice(order, total_old, gone, at, keys % n, total)
    _shift_starts(start, old[:m], new[:m], n_cells)
    for q in range(m):
        cells[moved[q]] = new[q] if new[q] < n_cells else -1
    return total


@numba.njit(cache=True)
def _splice(order, total_old, gone, at, entering, total):
    """`order[:total_old]` without the entries at places `gone` and with
    `entering[e]` before the old entry at `at[e]` (both ascending), into
    `order[:total]`."""
    out = np.empty(total, order.dtype)
    src = 0
    o = 0
    d = 0
    e = 0
    while d < gone.shape[0] or e < at.shape[0]:
        enter = e < at.shape[0] and (d >= gone.shape[0] or at[e] <= gone[d])
        upto = at[e] if enter else gone[d]
        _copy(out, o, order, src, upto - src)
        o += upto - src
        if enter:
            src = upto
            out[o] = entering[e]
            o += 1
            e += 1
        else:
            src = upto + 1
            d += 1
    _copy(out, o, order, src, total_old - src)
    _copy(order, 0, out, 0, total)


@numba.njit(cache=True, inline="always")
def _copy(dst, d0, src, s0, count):
    """`dst[d0:d0 + count] = src[s0:s0 + count]` (not overlapping) as a
    loop over views, which LLVM vectorises (see `_add`)."""
    vd = dst[d0 : d0 + count]
    vs = src[s0 : s0 + count]
    for t in range(count):
        vd[t] = vs[t]


@numba.njit(cache=True)
def _shift_starts(start, old, new, n_cells):
    """Cell starts after points moved from cells `old` to cells `new` (cell
    n_cells: masked out): start[c] counts the entries of the cells below
    c, so each move shifts the starts past its old cell down and those
    past its new cell up, in one pass from the first such cell."""
    events = np.empty(2 * old.shape[0], np.int64)  # cell * 2 + (1: in, 0: out)
    v = 0
    for q in range(old.shape[0]):
        if old[q] < n_cells:
            events[v] = old[q] * 2
            v += 1
        if new[q] < n_cells:
            events[v] = new[q] * 2 + 1
            v += 1
    events = np.sort(events[:v])
    shift = 0
    c0 = 0
    v = 0
    while v < events.shape[0]:
        cell = events[v] // 2
        if shift != 0:
            _add(start, c0, cell + 1, shift)
        c0 = cell + 1
        while v < events.shape[0] and events[v] // 2 == cell:
            shift += 1 if events[v] % 2 else -1
            v += 1
    if shift != 0:
        _add(start, c0, n_cells + 1, shift)


@numba.njit(cache=True, inline="always")
def _add(a, lo, hi, value):
    """`a[lo:hi] += value` as a loop from 0 over a view, which LLVM
    vectorises: a loop from `lo` over `a` itself keeps numba's check for a
    negative index on every element, and stays scalar (over the item grid's
    2 M starts at N = 100,000, 0.81 ms a step against 0.10)."""
    v = a[lo:hi]
    for t in range(v.shape[0]):
        v[t] += value


@numba.njit(cache=True, inline="always")
def _grid_cell(points, mask, j, x0, y0, cs, gx, gy):
    """Point j's cell, or gx * gy (the virtual cell) when masked out."""
    if not mask[j]:
        return gx * gy
    cx, cy = _cell(points[j, 0], points[j, 1], x0, y0, cs, gx, gy)
    return cy * gx + cx


@numba.njit(cache=True)
def _move_entry(j, a, b, n_cells, start, order):
    """Move point j from cell a to cell b of a counting-sort grid, keeping
    every cell in index order (cell n_cells: not stored)."""
    if a < b:  # the entries after j, up to the end of cell b, move down one
        p = start[a]
        while order[p] != j:
            p += 1
        end = start[b + 1] if b < n_cells else start[n_cells]
        for t in range(p, end - 1):
            order[t] = order[t + 1]
        _add(start, a + 1, b + 1, -1)
        if b == n_cells:
            return
    else:  # the entries from the end of cell b up to j move up one
        p = start[n_cells]
        if a < n_cells:
            p = start[a]
            while order[p] != j:
                p += 1
        for t in range(p, start[b + 1], -1):
            order[t] = order[t - 1]
        _add(start, b + 1, a + 1, 1)
    # j goes into the free slot at the end of cell b, then down to its place
    q = start[b + 1] - 1
    while q > start[b] and order[q - 1] > j:
        order[q] = order[q - 1]
        q -= 1
    order[q] = j


@numba.njit(cache=True)
def sense(pos, mask, x0, y0, cs, gx, gy, start, order, cells, fresh, near_fresh,
          count, cast):  # fmt: skip
    """A whole step's sensing: the robot grid (`fill_grid`), then
    `cast_rays(*cast)`, its contact count in `count[0]` (the world's kernel
    in the fused pass). Sets `fresh[0]` (the grid matches the positions)
    and `near_fresh[0]` (so do the cast's `near` counts: `move_robots` may
    use them)."""
    fill_grid(pos, mask, x0, y0, cs, gx, gy, start, order, cells)
    fresh[0] = True
    count[0] = cast_rays(*cast)
    near_fresh[0] = True


def wall_cells(segments, x0, y0, cs, gx, gy, margin):
    """For each cell, the segments within `margin` of any point of the cell.

    Built once per world (NumPy); conservative: a segment is listed when its
    distance to the cell centre is at most margin + half the cell diagonal.
    A cell lists its segments in index order. Only the cells of a segment's
    bounding box (grown by that reach and a cell) are measured: at N =
    100,000 the grid has 2 M cells, and measuring every cell for every
    segment, with a Python list per cell, took 2 s of the set-up.
    """
    segments = np.asarray(segments, np.float64).reshape(-1, 4)
    reach = margin + cs * math.sqrt(2) / 2
    cells, walls = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    for s, seg in enumerate(segments):
        ix = _centre_range(min(seg[0], seg[2]), max(seg[0], seg[2]), reach, x0, cs, gx)
        iy = _centre_range(min(seg[1], seg[3]), max(seg[1], seg[3]), reach, y0, cs, gy)
        mx, my = np.meshgrid(ix, iy)  # row-major: cell = iy * gx + ix ascending
        centres = np.c_[x0 + (mx.ravel() + 0.5) * cs, y0 + (my.ravel() + 0.5) * cs]
        # a point at a cell's corner is exactly half a diagonal from its
        # centre: the slack keeps rounding from leaving its segment out
        near = point_segment_distance(centres, seg) <= reach * (1 + 1e-12) + 1e-12
        cells.append((my.ravel() * gx + mx.ravel())[near])
        walls.append(np.full(int(near.sum()), s, np.int64))
    cells, walls = np.concatenate(cells), np.concatenate(walls)
    start = np.zeros(gx * gy + 1, INDEX)
    start[1:] = np.cumsum(np.bincount(cells, minlength=gx * gy))
    # stable: within a cell the segments keep their index order
    return start, walls[np.argsort(cells, kind="stable")].astype(INDEX)


def _centre_range(lo, hi, reach, origin, cs, cells):
    """Indices of the cells whose centre may lie within `reach` of [lo, hi]
    on one axis: one cell wider each side than the exact bound, so that
    rounding never leaves one out."""
    first = max(math.floor((lo - reach - origin) / cs - 0.5) - 1, 0)
    last = min(math.ceil((hi + reach - origin) / cs - 0.5) + 1, cells - 1)
    return np.arange(first, last + 1, dtype=np.int64)


def point_segment_distance(points, seg):
    """Distance from each of `points` (k, 2) to the segment (ax, ay, bx, by)."""
    a = np.asarray(seg[:2], np.float64)
    e = np.asarray(seg[2:], np.float64) - a
    w = np.asarray(points, np.float64) - a
    ee = float(e @ e)
    q = np.clip((w @ e) / ee, 0.0, 1.0) if ee > 0 else np.zeros(len(w))
    return np.hypot(w[:, 0] - q * e[0], w[:, 1] - q * e[1])


@numba.njit(cache=True, inline="always")
def _seg_dist2(px, py, segments, s):
    """Squared distance from (px, py) to segment s of the (S, 4) array."""
    ax = segments[s, 0]
    ay = segments[s, 1]
    ex = segments[s, 2] - ax
    ey = segments[s, 3] - ay
    wx = px - ax
    wy = py - ay
    ee = ex * ex + ey * ey
    q = 0.0
    if ee > 0.0:
        q = (wx * ex + wy * ey) / ee
        q = min(max(q, 0.0), 1.0)
    dx = wx - q * ex
    dy = wy - q * ey
    return dx * dx + dy * dy


#: On a large grid (`large_grid`) the ray cast reads the walls from an
#: index of blocks of WALL_BLOCK x WALL_BLOCK grid cells
#: (`cast_wall_cells`): at N = 100,000 the index of single cells is 8 MiB,
#: which every cast streamed for the 1.3 % of cells near a wall; over
#: blocks of 16 cells it is 0.5 MiB, and the robots near a wall test a few
#: more segments, which the reach test then skips. A small grid's index
#: stays in the cache, and its robots, most of them near a wall in the
#: thesis arenas, would test 1.7 segments a step instead of 0.6 (N = 50).
WALL_BLOCK = 4


def cast_wall_cells(segments, x0, y0, cs, gx, gy, margin):
    """The wall index `cast_rays` takes: `wall_cells` over blocks of
    WALL_BLOCK x WALL_BLOCK cells of the grid (x0, y0, cs, gx, gy) when the
    grid is large (`large_grid`), else over its cells. A block lists every
    segment within `margin` of any of its points, so a robot's block holds
    at least the segments its cell would, in index order."""
    if not large_grid(gx * gy):
        return wall_cells(segments, x0, y0, cs, gx, gy, margin)
    k = WALL_BLOCK
    return wall_cells(segments, x0, y0, cs * k, -(-gx // k), -(-gy // k), margin)


@numba.njit(cache=True, inline="always")
def _wall_block(cx, cy, gx, k):
    """The entry of cell (cx, cy) in a wall index over blocks of k x k
    cells (k = 1: the cell's own)."""
    return (cy // k) * ((gx + k - 1) // k) + cx // k


def ray_directions(n_rays: int) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of the ray angles relative to the heading."""
    a = 2.0 * np.pi * np.arange(n_rays) / n_rays
    return np.cos(a), np.sin(a)


#: Robots cast in grid order (a large grid) have their position, heading
#: and trig rows gathered this many at a time, in loads that do not wait
#: on each other: read robot by robot, each robot's work began with a
#: cache miss. In the running step (benchmark --stages) the sensing at
#: N = 100,000 went from 396-440 to 328 ns per robot-step.
CAST_BLOCK = 64


@numba.njit(cache=True)
def _gather_rows(r_order, first, pos, heading, trig, rows):
    """Rows (x, y, heading, trig) of the robots at `first`, `first + 1`, ...
    of the grid order, as many as `rows` holds or are left."""
    for q in range(min(rows.shape[0], r_order.shape[0] - first)):
        i = r_order[first + q]
        rows[q, 0] = pos[i, 0]
        rows[q, 1] = pos[i, 1]
        rows[q, 2] = heading[i]
        rows[q, 3] = trig[i, 0]
        rows[q, 4] = trig[i, 1]
        rows[q, 5] = trig[i, 2]


@numba.njit(cache=True, parallel=True)
def _start_threads(out):
    """A parallel kernel of no use but to start numba's threading layer."""
    for k in numba.prange(out.shape[0]):
        out[k] = k


# OpenMP's idle threads spin by default: between two parallel casts (half
# of a step) the other core then burned its time for nothing, and a run
# at N = 30,000 took twice its wall time in CPU time. Passive ones sleep,
# at no cost in wall time measured here. A user's own setting stands; it
# is read when the threading layer starts, just below.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# The cast's parallel part, compiled into the fused steps and loaded from
# numba's cache as part of them, does not start numba's threading layer
# (LLVM then aborts on a missing symbol); calling any parallel kernel does.
_start_threads(np.zeros(1))

#: On a large grid the cast's robots, in grid order, are shared among
#: numba's threads in chunks of this many (`_cast_chunks`)...
CAST_CHUNK = 16 * CAST_BLOCK
#: ... from this many robots. On this project's 2-core machine (a shared
#: VM) two threads ran the step at N = 100,000 1.3-1.5x as fast as one,
#: at N = 30,000 as fast or faster, and at N = 10,000 and 20,000 now
#: faster, now up to a sixth slower: there the cast's results fit in the
#: shared cache, and the half another core wrote has to move back to the
#: core that reads it in the rest of the step.
CAST_THREADS_FROM = 30_000


@numba.njit(cache=True)
def _cast_range(
    lo,
    hi,
    in_grid_order,
    list_pairs,
    pos,
    heading,
    radius,
    ray_cos,
    ray_sin,
    ray_range,
    r_start,
    r_order,
    item_pos,
    item_radius,
    i_start,
    i_order,
    segments,
    w_start,
    w_list,
    x0,
    y0,
    cs,
    gx,
    gy,
    dist,
    hit,
    first_dist,
    first_layer,
    first_hit,
    seen_by,
    seen,
    near,
    near_d2,
    near_ids,
    trig,
):
    """`cast_rays` for the robots at `lo` to `hi - 1` of the cast's order
    (the grid order when `in_grid_order`, else the index order), with
    scratch of its own; with `list_pairs` (index order only, from robot
    0) it also lists the rays' robot pairs and returns their count (else
    0: `cast_rays` lists them after)."""
    n = pos.shape[0]
    n_rays = ray_cos.shape[0]
    half = n_rays // 2
    ux = np.empty(n_rays)
    uy = np.empty(n_rays)
    # per-robot scratch in L1; written out once per robot
    ld = np.empty((3, n_rays))
    lh = np.empty((3, n_rays), np.int64)
    reach_r2 = (2.0 * radius + ray_range) ** 2
    reach_i2 = (radius + ray_range + item_radius) ** 2
    rad_r2 = radius * radius
    rad_i2 = item_radius * item_radius
    # a wall farther than radius + ray_range from the centre cannot be hit;
    # the slack keeps rounding from ever skipping a wall the rays would hit
    reach_w2 = ((radius + ray_range) * (1.0 + 1e-9) + 1e-6) ** 2
    n_seen = 0
    layers = dist.shape[1] == n and hit.shape[1] == n
    listing = near_ids.shape[1] == NEAR_COLUMNS
    # the wall index is over cells or over blocks (`cast_wall_cells`)
    wall_k = 1 if w_start.shape[0] == gx * gy + 1 else WALL_BLOCK
    rows = np.empty((CAST_BLOCK, 6))
    block = CAST_BLOCK if in_grid_order else max(hi - lo, 1)
    for block_start in range(lo, hi, block):
        if in_grid_order:
            _gather_rows(r_order, block_start, pos, heading, trig, rows)
        for idx0 in range(block_start, min(hi, block_start + block)):
            if in_grid_order:
                i = r_order[idx0]
                slot = idx0 - block_start
                px, py, hd = rows[slot, 0], rows[slot, 1], rows[slot, 2]
                trig_h, c, s = rows[slot, 3], rows[slot, 4], rows[slot, 5]
            else:
                i = idx0
                px, py, hd = pos[i, 0], pos[i, 1], heading[i]
                trig_h, c, s = trig[i, 0], trig[i, 1], trig[i, 2]
            if trig_h != hd:  # else (heading, cos, sin) as the last move left them
                c = math.cos(hd)
                s = math.sin(hd)
            for k in range(n_rays):
                ux[k] = c * ray_cos[k] - s * ray_sin[k]
                uy[k] = s * ray_cos[k] + c * ray_sin[k]
            # lh is read only where ld says a layer's ray hit (below the range)
            ld[:] = ray_range
            cx, cy = _cell(px, py, x0, y0, cs, gx, gy)
            near_w = 0
            min_w = math.inf
            wb = _wall_block(cx, cy, gx, wall_k)
            for idx in range(w_start[wb], w_start[wb + 1]):
                w = w_list[idx]
                d2 = _seg_dist2(px, py, segments, w)
                if d2 > reach_w2:
                    continue
                min_w = min(min_w, d2)
                if listing and near_w < NEAR_WALLS:
                    near_ids[i, NEAR_ROBOTS + NEAR_ITEMS + near_w] = w
                near_w += 1
                ax = segments[w, 0]
                ay = segments[w, 1]
                ex = segments[w, 2] - ax
                ey = segments[w, 3] - ay
                for k in range(n_rays):
                    denom = ux[k] * ey - uy[k] * ex
                    if abs(denom) < 1e-12:
                        continue
                    wx = ax - (px + radius * ux[k])
                    wy = ay - (py + radius * uy[k])
                    t = (wx * ey - wy * ex) / denom
                    q = (wx * uy[k] - wy * ux[k]) / denom
                    # both stored either way: a store under a condition became
                    # a masked vector store, slow on this machine class
                    better = 0.0 <= q <= 1.0 and 0.0 <= t < ld[0, k]
                    ld[0, k] = t if better else ld[0, k]
                    lh[0, k] = w if better else lh[0, k]
            # the three cells of a grid row are contiguous in the sorted order,
            # so each row is one loop (fewer unpredictable branches than 3 cells)
            x_lo = max(cx - 1, 0)
            x_hi = min(cx + 1, gx - 1)
            # robots (layer 1) and items (layer 2) are written out separately on
            # purpose: choosing arrays inside the loop costs a reference-count
            # update per assignment, which dominated this kernel
            near_r = 0
            near_i = 0
            min_r = math.inf
            min_i = math.inf
            # the robots and items within reach are listed in `near_ids` as
            # they are found, for the move (a second scan of their own, as
            # the lists once had, made the sensing at N = 100,000 0-15 %
            # longer in three alternating pairs; see benchmarks.md)
            for ny in range(max(cy - 1, 0), min(cy + 2, gy)):
                row = ny * gx
                for idx in range(r_start[row + x_lo], r_start[row + x_hi + 1]):
                    j = r_order[idx]
                    wx = pos[j, 0] - px
                    wy = pos[j, 1] - py
                    d2 = wx * wx + wy * wy
                    if j != i:
                        min_r = min(min_r, d2)
                        if d2 <= reach_r2:
                            if listing and near_r < NEAR_ROBOTS:
                                near_ids[i, near_r] = j
                            near_r += 1
                            # fmt: off
                            _disc(wx, wy, d2, rad_r2, radius, ux, uy, half, ld, lh,
                                  1, j)
                            # fmt: on
                for idx in range(i_start[row + x_lo], i_start[row + x_hi + 1]):
                    j = i_order[idx]
                    wx = item_pos[j, 0] - px
                    wy = item_pos[j, 1] - py
                    d2 = wx * wx + wy * wy
                    min_i = min(min_i, d2)
                    if d2 <= reach_i2:
                        if listing and near_i < NEAR_ITEMS:
                            near_ids[i, NEAR_ROBOTS + near_i] = j
                        near_i += 1
                        _disc(wx, wy, d2, rad_i2, radius, ux, uy, half, ld, lh, 2, j)
            near[i, 0] = near_r
            near[i, 1] = near_i
            near[i, 2] = near_w
            near_d2[i, 0] = min_r
            near_d2[i, 1] = min_i
            near_d2[i, 2] = min_w
            if layers:
                for layer in range(3):
                    for k in range(n_rays):
                        dist[layer, i, k] = ld[layer, k]
                        hit[layer, i, k] = (
                            lh[layer, k] if ld[layer, k] < ray_range else -1
                        )
            for k in range(n_rays):
                # a layer's ray has hit something exactly when its distance is
                # below the range, so the first hit is the smallest distance,
                # the lower layer on a tie (written out: a third of the cast
                # was this loop over layers)
                best = ld[0, k]
                first = 0
                h = lh[0, k]
                if ld[1, k] < best:
                    best = ld[1, k]
                    first = 1
                    h = lh[1, k]
                if ld[2, k] < best:
                    best = ld[2, k]
                    first = 2
                    h = lh[2, k]
                if best >= ray_range:
                    first = -1
                    h = -1
                first_dist[i, k] = best
                first_layer[i, k] = first
                first_hit[i, k] = h
            # a ray can hit only a robot within reach; a loop of its own keeps
            # the one above free of the pairs' counter
            if near_r and list_pairs:
                for k in range(n_rays):
                    if first_layer[i, k] == 1:
                        seen_by[n_seen] = i
                        seen[n_seen] = first_hit[i, k]
                        n_seen += 1
    return n_seen


@numba.njit(cache=True, parallel=True)
def _cast_chunks(in_grid_order, args):
    """`_cast_range` over the grid order (`in_grid_order`) or the index
    order in chunks of CAST_CHUNK robots, shared among numba's threads
    (each robot's results are its own rows); `args` are `cast_rays`'s."""
    n = args[0].shape[0]
    for chunk in numba.prange((n + CAST_CHUNK - 1) // CAST_CHUNK):
        lo = chunk * CAST_CHUNK
        _cast_range(lo, min(n, lo + CAST_CHUNK), in_grid_order, False, *args)


@numba.njit(cache=True)
def cast_rays(
    pos,
    heading,
    radius,
    ray_cos,
    ray_sin,
    ray_range,
    r_start,
    r_order,
    item_pos,
    item_radius,
    i_start,
    i_order,
    segments,
    w_start,
    w_list,
    x0,
    y0,
    cs,
    gx,
    gy,
    dist,
    hit,
    first_dist,
    first_layer,
    first_hit,
    seen_by,
    seen,
    near,
    near_d2,
    near_ids,
    trig,
    large,
    numbered,
):
    """Cast every robot's rays against walls, robots and items.

    Ray k points at heading + angle k, with (ray_cos, ray_sin) the cos and
    sin of those relative angles (`ray_directions`; an even ray count is
    assumed, so rays k and k + R/2 are opposite and share one projection).
    Fills the first hit over all layers: `first_dist[robot, ray]`
    (distance from the body edge, capped at `ray_range`),
    `first_layer[robot, ray]` (layer index, -1 when nothing is hit) and
    `first_hit[robot, ray]` (index of what was hit in that layer, -1).
    If `dist` and `hit` hold every robot (shape (3, N, R); (3, 0, R) skips
    them), they get each layer's own hit: `dist[layer, robot, ray]` and
    `hit[layer, robot, ray]` (index, -1) — the cast's largest output, so it
    is written only for a scenario that reads it.
    The rays whose first hit is a robot are also listed as pairs
    (`seen_by[m]` cast the ray, `seen[m]` was hit), m < the returned count.
    `near[robot]` counts the other robots within 2 * radius + ray_range,
    the items within radius + ray_range + item_radius and the walls within
    radius + ray_range of its centre, and `near_d2[robot]` a squared
    distance from its centre for each: that of the nearest robot or item
    centre its grid cells hold, and of the nearest wall within reach (inf
    when none) — never more than the nearest within reach, which is what
    lets the move skip checks that cannot find anything. If `near_ids` has
    NEAR_COLUMNS columns (as the world keeps it), it lists the first
    NEAR_ROBOTS, NEAR_ITEMS and NEAR_WALLS of them (in that order of
    column blocks), what `move_robots` reads instead of the grid. With
    `large` (a grid too large for the cache: `large_grid`) and the lists,
    the robots are cast in grid order (`r_order`, when it holds every
    robot), so that robots next to each other in space, whose cells and
    neighbours are the same memory, follow each other, unless `numbered`
    says that their index order is close to it already (robots
    renumbered in grid order as they move, `swarmkit.renumbering`): they
    are then cast in index order, reading their own rows in sequence. On
    a large grid from CAST_THREADS_FROM robots the cast runs on numba's
    threads. The results do not depend on the order.
    The walls come from `w_start`, `w_list` as `cast_wall_cells` builds
    them (over blocks of cells), with a margin of at least
    radius + ray_range.
    `trig[robot]` is (heading, cos, sin) as the last move computed them:
    used when the heading is still that value (bit for bit), else computed.
    """
    n = pos.shape[0]
    listing = near_ids.shape[1] == NEAR_COLUMNS
    # robots renumbered in grid order are cast in index order: at N = 100,000
    # 7-8 % faster than through `r_order` on one world, the step 2-3 % in
    # runs alternating in one process (benchmarks.md, twentieth sitting)
    in_grid_order = large and not numbered and listing and r_start[gx * gy] == n
    # fmt: off
    args = (pos, heading, radius, ray_cos, ray_sin, ray_range, r_start, r_order,
            item_pos, item_radius, i_start, i_order, segments, w_start, w_list, x0,
            y0, cs, gx, gy, dist, hit, first_dist, first_layer, first_hit, seen_by,
            seen, near, near_d2, near_ids, trig)
    # fmt: on
    if large and n >= CAST_THREADS_FROM:
        _cast_chunks(in_grid_order, args)
    elif in_grid_order:
        _cast_range(0, n, True, False, *args)
    else:
        return _cast_range(0, n, False, True, *args)
    return _pairs_in_robot_order(first_layer, first_hit, seen_by, seen)


@numba.njit(cache=True)
def _pairs_in_robot_order(first_layer, first_hit, seen_by, seen):
    """List the rays whose first hit is a robot, in robot and ray order
    (`seen_by[m]` cast the ray, `seen[m]` was hit); returns their count."""
    n_seen = 0
    for i in range(first_layer.shape[0]):
        for k in range(first_layer.shape[1]):
            if first_layer[i, k] == 1:
                seen_by[n_seen] = i
                seen[n_seen] = first_hit[i, k]
                n_seen += 1
    return n_seen


#: Above this many grid cells the cell index (8 bytes per cell, for the
#: robots, the items and the walls) no longer fits in a core's cache, and
#: robots in index order, scattered over the arena, miss it at every
#: query: the cast then runs in grid order and the move prefetches the rows
#: it reads (`cast_rays`, `move_robots`). Below it both cost more than
#: they save (at N = 200 the prefetches made the move about a sixth longer).
LARGE_GRID_CELLS = 65_536


def large_grid(n_cells: int) -> bool:
    """Whether a grid of `n_cells` cells is too large for the cache: the
    cast then runs in grid order and reads the walls from blocks of cells,
    the move prefetches its rows, and robots are numbered in grid order."""
    return n_cells > LARGE_GRID_CELLS


@numba.njit(cache=True, inline="always")
def _disc(wx, wy, d2, rr, radius, ux, uy, half, ld, lh, layer, j):
    """Intersect the rays with one disc at offset (wx, wy) from the robot's
    centre (d2 = wx² + wy²), of radius sqrt(rr)."""
    for k in range(half):
        t = wx * ux[k] + wy * uy[k]
        perp2 = d2 - t * t
        if perp2 >= rr:
            continue
        h = math.sqrt(rr - perp2)
        if t + h > radius:  # ray k
            d = max(t - h - radius, 0.0)
            if d < ld[layer, k]:
                ld[layer, k] = d
                lh[layer, k] = j
        if h - t > radius:  # the opposite ray, k + half
            d = max(-t - h - radius, 0.0)
            if d < ld[layer, k + half]:
                ld[layer, k + half] = d
                lh[layer, k + half] = j


#: On a large grid the move asks for the positions on the near lists of
#: this many robots at a time, before moving them: in the running step
#: (benchmark --stages) the move at N = 100,000 went from 79-102 to 42-60
#: ns per robot-step and at N = 30,000 from 42 to 36; at N = 10,000 and
#: below, where the rows are in the cache, no change was measurable.
MOVE_BLOCK = 64


@numba.njit(cache=True)
def _prefetch_near(first, last, order, pos, item_pos, near, near_ids):
    """Prefetch the positions of the robots and items listed near robots
    `order[first:last]` (or `first` to `last - 1` when `order` is empty;
    the cast's `near_ids`; hints only)."""
    for k in range(first, last):
        i = order[k] if order.size > 0 else k
        for m in range(min(near[i, 0], NEAR_ROBOTS)):
            prefetch(pos, (near_ids[i, m], 0))
        for m in range(min(near[i, 1], NEAR_ITEMS)):
            prefetch(item_pos, (near_ids[i, NEAR_ROBOTS + m], 0))


#: Robots `order[k + MOVE_AHEAD]` have their neighbours' positions and
#: `order[k + 2 MOVE_AHEAD]` their own rows prefetched while robot order[k]
#: moves (`_move_range`).
MOVE_AHEAD = 4


@numba.njit(cache=True, inline="always")
def _prefetch_rows(i, pos, heading, speed, turn, active, near, near_d2, near_ids,
                   trig, actual_speed, collided, on_item):  # fmt: skip
    """Prefetch robot i's rows of the move's per-robot arrays (hints only)."""
    prefetch(pos, (i, 0))
    prefetch(heading, (i,))
    prefetch(speed, (i,))
    prefetch(turn, (i,))
    prefetch(active, (i,))
    prefetch(near, (i, 0))
    prefetch(near_d2, (i, 0))
    for m in range(0, NEAR_COLUMNS, 8):  # 8 int64 per 64-byte line
        prefetch(near_ids, (i, m))
    prefetch(near_ids, (i, NEAR_COLUMNS - 1))
    prefetch(trig, (i, 0))
    prefetch(actual_speed, (i,))
    prefetch(collided, (i,))
    prefetch(on_item, (i,))


#: From this many robots on a large grid, the move runs the robots apart
#: from all others on numba's threads (as the cast, `CAST_THREADS_FROM`),
#: in chunks of MOVE_CHUNK.
MOVE_THREADS_FROM = CAST_THREADS_FROM
MOVE_CHUNK = 16 * MOVE_BLOCK


@numba.njit(cache=True)
def move_robots(
    pos,
    heading,
    speed,
    turn,
    active,
    radius,
    r_start,
    r_order,
    item_pos,
    item_active,
    item_radius,
    item_footprint,
    i_start,
    i_order,
    segments,
    w_start,
    w_list,
    x0,
    y0,
    cs,
    gx,
    gy,
    actual_speed,
    collided,
    on_item,
    near,
    near_d2,
    near_ids,
    near_fresh,
    robot_reach,
    item_reach,
    trig,
    threads,
    large,
):
    """Turn, then move every robot in index order, resolving collisions.

    A move that would overlap a wall, a robot or an active solid item (any
    item when `item_radius` > 0; none when it is 0) is retried
    once with the speed lowered by 1 px/step (Roborobo's rule); if that
    collides too the robot stays put with speed 0. Rotation always applies.
    Robots with `active[i]` False stand still (no turn, no move).
    A robot that turns leaves (heading, cos, sin) in `trig[i]` for the next
    ray cast. Afterwards `on_item[i]` is the active item whose footprint holds robot
    i's centre (distance < `item_footprint`), or -1.

    The grids are those of the step's start; cells must be at least
    2 * radius + 2 * max speed wide, so a robot that moved is still found.

    With `near_fresh` True, `near`, `near_d2` and `near_ids` are the ray
    cast's counts, nearest squared distances and lists at these positions
    of the robots within `robot_reach`, the items within `item_reach` and
    the walls within `robot_reach - radius` of each robot (`cast_rays`).
    Everything a robot can touch this step is that near, so a robot whose
    lists are complete checks only them (the same result as the grid
    scans: a collision is any overlap, whatever the order; item footprints
    never overlap), and a robot whose nearest robot, item or wall is
    farther than it can reach this step skips that scan. The lists are one
    short row per robot where the grid scans go through up to nine cells
    for each of robots and items (`near_ids` with NEAR_COLUMNS columns;
    none: the grid scans). With `large` (a grid too large for the cache:
    `large_grid`) the move prefetches the rows it is about to read.

    With `threads` (numba has more than one thread: the caller says, as
    the count read here would keep the function from numba's cache), on a
    large grid with the lists fresh, a swarm of MOVE_THREADS_FROM robots
    or more moves in two parts with the same result: first, on numba's
    threads, the robots apart (inactive, or with no other robot
    within reach of their move by the cast's nearest squared distance:
    nothing another robot does this step changes their move, and their
    move changes no other robot's), then the others in index order.
    """
    n = pos.shape[0]
    v_max = 0.0
    if near_fresh[0]:
        for j in range(n):
            v_max = max(v_max, abs(speed[j]))
    # fmt: off
    args = (pos, heading, speed, turn, active, radius, r_start, r_order, item_pos,
            item_active, item_radius, item_footprint, i_start, i_order, segments,
            w_start, w_list, x0, y0, cs, gx, gy, actual_speed, collided, on_item,
            near, near_d2, near_ids, near_fresh, robot_reach, item_reach, trig,
            v_max, large)
    # fmt: on
    listing = near_ids.shape[1] == NEAR_COLUMNS
    all_of_them = np.empty(0, np.bool_)  # no flags: move every robot listed
    # a literal 0 as the first robot would compile `_move_range` (seconds)
    # a second time, for a first argument typed Literal[int](0)
    first = np.int64(0)
    # on one thread the two parts cost more than one pass (benchmarks.md)
    if threads and large and listing and near_fresh[0] and n >= MOVE_THREADS_FROM:
        touching = np.empty(n, np.bool_)
        _move_apart_chunks(args, touching)
        others = np.flatnonzero(touching)
        _move_range(first, others.size, others, all_of_them, args)
    else:  # no order: robots 0 to n - 1
        _move_range(first, n, np.empty(0, np.int64), all_of_them, args)


@numba.njit(cache=True, parallel=True)
def _move_apart_chunks(args, touching):
    """`_move_range` of the robots apart, in chunks shared among numba's
    threads (each robot's move writes its own rows and reads no row
    another's writes), marking the others `touching`; `args` are
    `_move_range`'s."""
    n = args[0].shape[0]
    every = np.empty(0, np.int64)
    for chunk in numba.prange((n + MOVE_CHUNK - 1) // MOVE_CHUNK):
        lo = chunk * MOVE_CHUNK
        _move_range(lo, min(n, lo + MOVE_CHUNK), every, touching, args)


@numba.njit(cache=True)
def _move_range(lo, hi, order, touching, args):
    """`move_robots` for robots `order[lo:hi]` (increasing), or robots lo to
    hi - 1 when `order` is empty; with `touching` (one flag per robot, else
    empty) only those apart, flagging the others; `args` are
    `move_robots`'s arguments up to `trig`, then `v_max`, the largest
    |speed| of the swarm (0 when the near counts are not fresh), and
    `large`."""
    # fmt: off
    (pos, heading, speed, turn, active, radius, r_start, r_order, item_pos,
     item_active, item_radius, item_footprint, i_start, i_order, segments,
     w_start, w_list, x0, y0, cs, gx, gy, actual_speed, collided, on_item, near,
     near_d2, near_ids, near_fresh, robot_reach, item_reach, trig, v_max,
     large) = args
    # fmt: on
    # the inlined checks take these per robot: called from Python (not
    # from a fused pass, which borrows everything) each took a reference
    pos = borrow(pos)
    item_pos = borrow(item_pos)
    item_active = borrow(item_active)
    segments = borrow(segments)
    near = borrow(near)
    near_ids = borrow(near_ids)
    i_start = borrow(i_start)
    i_order = borrow(i_order)
    on_item = borrow(on_item)
    two_pi = 2.0 * math.pi
    rr = (2.0 * radius) ** 2
    # item_radius 0: items do not block (robots drive over them)
    ri = (radius + item_radius) ** 2 if item_radius > 0.0 else -1.0
    r2 = radius * radius
    fp2 = item_footprint * item_footprint
    # Robot i can touch robot j this step only if their start positions are
    # closer than 2 r + |v_i| + |v_j|, an item only within
    # max(r + item radius, footprint) + |v_i| and a wall within r + |v_i|:
    # with the nearest farther at the start (the cast measured), the grid
    # scans can find nothing.
    use_near = near_fresh[0]
    item_touch = max(radius + item_radius if item_radius > 0.0 else 0.0,
                     item_footprint)  # fmt: skip
    slack = 1e-6 * (1.0 + robot_reach + item_reach)  # rounding never matters
    wall_reach = robot_reach - radius
    listing = near_ids.shape[1] == NEAR_COLUMNS
    prefetching = large and listing and use_near
    ordered = order.size > 0
    apart_only = touching.size > 0
    for k in range(lo, hi):
        if ordered:  # scattered rows: the hardware does not see them coming
            if k + 2 * MOVE_AHEAD < hi:
                _prefetch_rows(order[k + 2 * MOVE_AHEAD], pos, heading, speed, turn,
                               active, near, near_d2, near_ids, trig, actual_speed,
                               collided, on_item)  # fmt: skip
            if prefetching and k + MOVE_AHEAD < hi:
                _prefetch_near(k + MOVE_AHEAD, k + MOVE_AHEAD + 1, order, pos,
                               item_pos, near, near_ids)  # fmt: skip
        elif prefetching and (k - lo) % MOVE_BLOCK == 0:
            _prefetch_near(k, min(hi, k + MOVE_BLOCK), order, pos, item_pos, near,
                           near_ids)  # fmt: skip
        i = order[k] if ordered else k
        v_i = abs(speed[i])
        touch_r = 2.0 * radius + v_i + v_max + slack
        reach_r = use_near and touch_r < robot_reach
        scan_r = not (reach_r and near_d2[i, 0] >= touch_r * touch_r)
        if apart_only:
            touching[i] = scan_r and active[i]
            if touching[i]:
                continue
        actual_speed[i] = 0.0
        collided[i] = False
        touch_i = item_touch + v_i + slack
        touch_w = radius + v_i + slack
        reach_i = use_near and touch_i < item_reach
        reach_w = use_near and touch_w < wall_reach
        scan_i = not (reach_i and near_d2[i, 1] >= touch_i * touch_i)
        scan_w = not (reach_w and near_d2[i, 2] >= touch_w * touch_w)
        # fmt: off
        listed = (listing and reach_r and reach_i and reach_w
                  and near[i, 0] <= NEAR_ROBOTS and near[i, 1] <= NEAR_ITEMS
                  and near[i, 2] <= NEAR_WALLS)
        # fmt: on
        if active[i]:  # inactive robots stand still
            h = heading[i] + turn[i]
            while h >= math.pi:
                h -= two_pi
            while h < -math.pi:
                h += two_pi
            heading[i] = h
            c = math.cos(h)
            s = math.sin(h)
            trig[i, 0] = h  # for the next ray cast
            trig[i, 1] = c
            trig[i, 2] = s
            v = speed[i]
            for _attempt in range(2):
                x = pos[i, 0] + v * c
                y = pos[i, 1] + v * s
                if listed:  # the cast's lists: no grid
                    blocked = _blocked_listed(i, x, y, pos, item_pos, item_active,
                                              segments, near, near_ids, rr, ri,
                                              r2, scan_r)  # fmt: skip
                else:  # the grid scans, written here: as a function of their
                    # own (even inlined) they made the move 1.8x slower
                    blocked = False
                    if scan_w or scan_r or scan_i:  # else nothing it can reach
                        cx, cy = _cell(x, y, x0, y0, cs, gx, gy)
                        cell = cy * gx + cx
                        w_end = w_start[cell + 1] if scan_w else w_start[cell]
                        for idx in range(w_start[cell], w_end):
                            w = w_list[idx]
                            if _seg_dist2(x, y, segments, w) < r2:
                                blocked = True
                                break
                        x_lo = max(cx - 1, 0)
                        x_hi = min(cx + 1, gx - 1)
                        ny = max(cy - 1, 0)
                        y_end = min(cy + 2, gy) if (scan_r or scan_i) else ny
                        while not blocked and ny < y_end:
                            row = ny * gx
                            if scan_r:
                                for idx in range(
                                    r_start[row + x_lo], r_start[row + x_hi + 1]
                                ):
                                    j = r_order[idx]
                                    dx = pos[j, 0] - x
                                    dy = pos[j, 1] - y
                                    if j != i and dx * dx + dy * dy < rr:
                                        blocked = True
                                        break
                            if scan_i:
                                for idx in range(
                                    i_start[row + x_lo], i_start[row + x_hi + 1]
                                ):
                                    j = i_order[idx]
                                    dx = item_pos[j, 0] - x
                                    dy = item_pos[j, 1] - y
                                    if item_active[j] and dx * dx + dy * dy < ri:
                                        blocked = True
                                        break
                            ny += 1
                if not blocked:
                    pos[i, 0] = x
                    pos[i, 1] = y
                    actual_speed[i] = v
                    break
                collided[i] = True
                if abs(v) > 1.0:
                    v = v - math.copysign(1.0, v)
                else:
                    break
        if not scan_i:
            on_item[i] = -1
            continue
        if listed:
            on_item[i] = -1
            for m in range(NEAR_ROBOTS, NEAR_ROBOTS + near[i, 1]):
                j = near_ids[i, m]
                dx = item_pos[j, 0] - pos[i, 0]
                dy = item_pos[j, 1] - pos[i, 1]
                if item_active[j] and dx * dx + dy * dy < fp2:
                    on_item[i] = j
            continue
        _footprint(
            i,
            pos,
            item_pos,
            item_active,
            fp2,
            i_start,
            i_order,
            x0,
            y0,
            cs,
            gx,
            gy,
            on_item,
        )


@numba.njit(cache=True)
def move_step(active, fresh, near_fresh, moved_once, pos, heading, speed, turn,
              *tail):  # fmt: skip
    """The world's move (`move_robots` with `tail`, its arguments after
    `active`) and its bookkeeping: `moved_once[0]` says whether the robot
    grid was fresh before the move (placement may then widen it by one
    move instead of rebuilding it); afterwards neither the grid (`fresh`)
    nor the cast's near counts (`near_fresh`) match the positions."""
    moved_once[0] = fresh[0]
    move_robots(pos, heading, speed, turn, active, *tail)
    fresh[0] = False
    near_fresh[0] = False


@numba.njit(cache=True)
def remove_items(items, m, delay, item_timer, uniforms, u_next, u_end, block, kind,
                 region, draws, n_batches, batch, placed, speed, moved_once, r_fresh,
                 r_cells, i_cells, *place_tail):  # fmt: skip
    """`World.remove_items(items[:m])` for a world whose candidates are
    uniform in a box or a disc (`kind`, `region`: see `candidates`): the
    items vanish; with `delay` 0 they are placed anew
    (`place_from_uniforms`); the item grid follows
    (`update_grid`). Returns False, having changed nothing, when fewer
    uniforms are left than the placement might use (those drawn end at
    `u_end[0]`, in blocks of `block`: see `place_from_uniforms`).

    `place_tail` are `place_items`'s arguments from `clearance` to `gy`
    (`World._place_tail`); `r_cells` and `i_cells` the robot and item
    grids' `cells` arrays.
    """
    drawn = uniforms[: u_end[0]]
    if delay == 0 and _batches_left(u_next[0], drawn.shape[0], block, batch) < (
        m * n_batches
    ):
        return False
    item_active = place_tail[8]
    for q in range(m):
        item_active[items[q]] = False
        item_timer[items[q]] = delay
    if delay == 0:
        slack = placement_slack(speed, moved_once, r_fresh, r_cells, *place_tail)
        place_from_uniforms(items[:m], 0, 0, 0, drawn, u_next, block, kind, region,
                            draws, n_batches, batch, placed, slack,
                            *place_tail)  # fmt: skip
    (_, _, _, _, _, _, _, item_pos, item_active, i_start, i_order, _, _, _, _,
     x0, y0, cs, gx, gy) = place_tail  # fmt: skip
    update_grid(item_pos, item_active, items[:m], x0, y0, cs, gx, gy, i_start,
                i_order, i_cells)  # fmt: skip
    return True


@numba.njit(cache=True)
def _batches_left(u, end, block, batch):
    """Batches of `batch` candidates left in uniforms drawn up to `end`,
    from `u` on, in blocks of `block` whose last uniforms, too few for a
    batch, are skipped."""
    if u >= end:
        return 0
    first_end = (u // block + 1) * block
    return (first_end - u) // (2 * batch) + (end - first_end) // block * (
        block // (2 * batch)
    )


@numba.njit(cache=True)
def placement_slack(speed, moved_once, r_fresh, r_cells, *place_tail):
    """How much farther placement must look around the robot grid's
    robots: 0 when the grid matches the positions; the last move's largest
    speed when the robots moved once since it was built (`moved_once[0]`);
    otherwise the grid is rebuilt first (and 0)."""
    (_, robots, robot_mask, _, r_start, r_order, _, _, _, _, _, _, _, _, _,
     x0, y0, cs, gx, gy) = place_tail  # fmt: skip
    slack = 0.0
    if r_fresh[0]:
        return slack
    if moved_once[0]:
        for i in range(speed.shape[0]):
            slack = max(slack, abs(speed[i]))
        return slack
    fill_grid(robots, robot_mask, x0, y0, cs, gx, gy, r_start, r_order, r_cells)
    r_fresh[0] = True
    return slack


#: the kinds of placement region (`World.placement_box`, `placement_disc`)
REGION_BOX, REGION_DISC = 0, 1


@numba.njit(cache=True)
def candidates(uniforms, u, k, batch, kind, region, draws):
    """The k candidates (k / `batch` batches) that `uniforms[u:u + 2k]`
    make, into `draws[:k]`, as the world's `sample_points(batch, rng)`
    would from the same uniforms, batch after batch:

    - `REGION_BOX`, region (lo_x, lo_y, span_x, span_y): ``lo +
      rng.random((batch, 2)) * span`` (two uniforms per candidate);
    - `REGION_DISC`, region (centre_x, centre_y, radius, 0): `disc_points`
      of the batch's 2 * batch uniforms.
    """
    if kind == REGION_BOX:
        for c in range(k):
            draws[c, 0] = uniforms[u + 2 * c] * region[2] + region[0]
            draws[c, 1] = uniforms[u + 2 * c + 1] * region[3] + region[1]
        return
    for b in range(k // batch):
        first = u + 2 * b * batch
        # fmt: off
        disc_points(uniforms[first:first + 2 * batch], region[0], region[1],
                    region[2], draws[b * batch:(b + 1) * batch])
        # fmt: on


@numba.njit(cache=True)
def disc_points(u, cx, cy, radius, out):
    """Points uniform in the disc of `radius` about (cx, cy) from the 2k
    uniforms `u` into `out[:k]`: the radius from the first k (radius *
    sqrt(u)), the angle from the next k (2 pi u), as ``rng.random(k)``
    then ``rng.uniform(0, 2 * np.pi, k)`` would draw them."""
    k = u.shape[0] // 2
    for j in range(k):
        r = radius * math.sqrt(u[j])
        a = 2.0 * math.pi * u[k + j]
        out[j, 0] = cx + r * math.cos(a)
        out[j, 1] = cy + r * math.sin(a)


@numba.njit(cache=True)
def place_from_uniforms(items, q, t, n_placed, uniforms, u_next, block, kind,
                        region, draws, n_batches, batch, placed, slack,
                        *place_tail):  # fmt: skip
    """`place_items` of `items` from `items[q]` (its try t, `n_placed`
    placed so far) with candidates uniform in a box or a disc: each
    candidate takes the next two of `uniforms` from `u_next[0]` on, as
    `candidates` maps them, and `u_next[0]` moves past what was used.
    `uniforms` are blocks of `block` (the last may be short): the last
    uniforms of a block, too few for a batch, are skipped.
    Returns (q, t, n_placed) where it stopped: q == len(items) when done,
    else the uniforms ran out (draw more, call again). `draws` is scratch
    for whole batches.
    """
    m = items.shape[0]
    cap = draws.shape[0] // batch
    while q < m:
        u = u_next[0]
        left = min((u // block + 1) * block, uniforms.shape[0]) - u
        if left < 2 * batch and u + left < uniforms.shape[0]:
            u += left  # the next block
            u_next[0] = u
            left = min(block, uniforms.shape[0] - u)
        # at most one batch per item left: the uniforms used are never
        # ahead of the order in which the items use them
        k = min(m - q, cap, left // (2 * batch)) * batch
        if k == 0:
            break
        candidates(uniforms, u, k, batch, kind, region, draws)
        q, t, b, n_placed = place_items(
            items, q, t, draws[:k], 0, n_batches, batch, placed, n_placed,
            *place_tail, slack,
        )  # fmt: skip
        u_next[0] = u + 2 * b * batch
    return q, t, n_placed


@numba.njit(cache=True)
def ray_pairs(count, seen_by, seen):
    """The ray cast's (robots, robots they see), `count[0]` pairs."""
    return seen_by[: count[0]], seen[: count[0]]


@numba.njit(cache=True, inline="always")
def _blocked_listed(i, x, y, pos, item_pos, item_active, segments, near, near_ids,
                    rr, ri, r2, robots):  # fmt: skip
    """Whether robot i at (x, y) overlaps a wall, robot or item of its lists
    (robots only with `robots`: else none is within reach)."""
    for m in range(NEAR_ROBOTS + NEAR_ITEMS, NEAR_ROBOTS + NEAR_ITEMS + near[i, 2]):
        if _seg_dist2(x, y, segments, near_ids[i, m]) < r2:
            return True
    for m in range(near[i, 0] if robots else 0):
        j = near_ids[i, m]
        dx = pos[j, 0] - x
        dy = pos[j, 1] - y
        if dx * dx + dy * dy < rr:
            return True
    for m in range(NEAR_ROBOTS, NEAR_ROBOTS + near[i, 1]):
        j = near_ids[i, m]
        dx = item_pos[j, 0] - x
        dy = item_pos[j, 1] - y
        if item_active[j] and dx * dx + dy * dy < ri:
            return True
    return False


@numba.njit(cache=True, inline="always")
def _footprint(
    i, pos, item_pos, item_active, fp2, i_start, i_order, x0, y0, cs, gx, gy, on_item
):
    """on_item[i] = the active item whose footprint holds robot i's centre."""
    on_item[i] = -1
    x = pos[i, 0]
    y = pos[i, 1]
    cx, cy = _cell(x, y, x0, y0, cs, gx, gy)
    x_lo = max(cx - 1, 0)
    x_hi = min(cx + 1, gx - 1)
    for ny in range(max(cy - 1, 0), min(cy + 2, gy)):
        row = ny * gx
        for idx in range(i_start[row + x_lo], i_start[row + x_hi + 1]):
            j = i_order[idx]
            dx = item_pos[j, 0] - x
            dy = item_pos[j, 1] - y
            if item_active[j] and dx * dx + dy * dy < fp2:
                on_item[i] = j


@numba.njit(cache=True)
def _pairs_pass(
    pos,
    a_mask,
    other,
    b_start,
    b_order,
    r2,
    same,
    x0,
    y0,
    cs,
    gx,
    gy,
    out_a,
    out_b,
    write,
):
    count = 0
    span = max(1, int(math.ceil(math.sqrt(r2) / cs)))
    for i in range(pos.shape[0]):
        if not a_mask[i]:
            continue
        px = pos[i, 0]
        py = pos[i, 1]
        cx, cy = _cell(px, py, x0, y0, cs, gx, gy)
        x_lo = max(cx - span, 0)
        x_hi = min(cx + span, gx - 1)
        for ny in range(max(cy - span, 0), min(cy + span + 1, gy)):
            row = ny * gx
            for idx in range(b_start[row + x_lo], b_start[row + x_hi + 1]):
                j = b_order[idx]
                if same and j == i:
                    continue
                dx = other[j, 0] - px
                dy = other[j, 1] - py
                if dx * dx + dy * dy < r2:
                    if write:
                        out_a[count] = i
                        out_b[count] = j
                    count += 1
    return count


@numba.njit(cache=True)
def pairs_within(
    pos, a_mask, other, b_start, b_order, radius, same, x0, y0, cs, gx, gy
):
    """All (a, b) with |pos[a] - other[b]| < radius, via b's grid.

    Any radius works: the search spans ceil(radius / cs) cells each way.

    `a_mask` selects the query points; with `same=True` the two sets are the
    same and a == b is skipped. Returns two int64 arrays, sorted by a.
    """
    r2 = radius * radius
    out_a = np.empty(0, np.int64)
    out_b = np.empty(0, np.int64)
    for write in (False, True):  # count, then fill arrays of the right size
        total = _pairs_pass(
            pos, a_mask, other, b_start, b_order, r2, same, x0, y0, cs, gx, gy,
            out_a, out_b, write,
        )  # fmt: skip
        if not write:
            out_a = np.empty(total, np.int64)
            out_b = np.empty(total, np.int64)
    return out_a, out_b


@numba.njit(cache=True)
def _overlaps_indexed(
    x, y, reach2, points, mask, start, order, recent, k, x0, y0, cs, gx, gy
):
    """Whether a masked point lies closer than sqrt(reach2) to (x, y): those
    in the grid's cells within k of (x, y)'s cell, and those in `recent`."""
    cx, cy = _cell(x, y, x0, y0, cs, gx, gy)
    for yy in range(max(cy - k, 0), min(cy + k, gy - 1) + 1):
        lo = start[yy * gx + max(cx - k, 0)]
        hi = start[yy * gx + min(cx + k, gx - 1) + 1]
        for t in range(lo, hi):
            j = order[t]
            if mask[j]:
                dx = points[j, 0] - x
                dy = points[j, 1] - y
                if dx * dx + dy * dy < reach2:
                    return True
    for t in range(recent.shape[0]):
        j = recent[t]
        if mask[j]:
            dx = points[j, 0] - x
            dy = points[j, 1] - y
            if dx * dx + dy * dy < reach2:
                return True
    return False


@numba.njit(cache=True)
def _walls_free(x, y, c2, segments, w_start, w_list, local, x0, y0, cs, gx, gy):
    """No wall closer than sqrt(c2): the cell's list if `local`, else all."""
    if local:
        cx, cy = _cell(x, y, x0, y0, cs, gx, gy)
        cell = cy * gx + cx
        for t in range(w_start[cell], w_start[cell + 1]):
            if _seg_dist2(x, y, segments, w_list[t]) < c2:
                return False
        return True
    for s in range(segments.shape[0]):  # noqa: SIM110 - numba has no all(genexpr)
        if _seg_dist2(x, y, segments, s) < c2:
            return False
    return True


@numba.njit(cache=True)
def first_free_indexed(
    candidates, clearance,
    robots, robot_mask, robot_radius, r_start, r_order, r_recent,
    items, item_mask, item_reach, i_start, i_order, i_recent,
    segments, w_start, w_list, wall_margin,
    x0, y0, cs, gx, gy, robot_slack,
):  # fmt: skip
    """`first_free` through the grids: the same answer in time independent
    of the swarm size. Robots and items are looked up in their counting-sort
    grids (masked points only) plus the `recent` indices placed since the
    grid was built; walls in the candidate cell's list when `clearance` is
    within the lists' margin, else all of them. Robots may have moved by up
    to `robot_slack` since their grid was built (their positions are read
    as they are now): the search reaches that much farther.
    """
    c2 = clearance * clearance
    rr = (clearance + robot_radius) ** 2
    ri = (clearance + item_reach) ** 2
    kr = int(math.ceil((clearance + robot_radius + robot_slack) / cs))
    ki = int(math.ceil((clearance + item_reach) / cs))
    local = clearance <= wall_margin
    for c in range(candidates.shape[0]):
        x = candidates[c, 0]
        y = candidates[c, 1]
        if not _walls_free(
            x, y, c2, segments, w_start, w_list, local, x0, y0, cs, gx, gy
        ):
            continue
        if _overlaps_indexed(
            x, y, rr, robots, robot_mask, r_start, r_order, r_recent,
            kr, x0, y0, cs, gx, gy,
        ):  # fmt: skip
            continue
        if _overlaps_indexed(
            x, y, ri, items, item_mask, i_start, i_order, i_recent,
            ki, x0, y0, cs, gx, gy,
        ):  # fmt: skip
            continue
        return c
    return -1


@numba.njit(cache=True)
def place_items(
    items, q, t, draws, b, n_batches, batch, placed, n_placed, clearance,
    robots, robot_mask, robot_radius, r_start, r_order, r_recent,
    item_pos, item_active, i_start, i_order,
    segments, w_start, w_list, wall_margin,
    x0, y0, cs, gx, gy, robot_slack,
):  # fmt: skip
    """Place `items[q:]` in order, each at the first free candidate of the
    next batches of `draws` (`batch` rows each, from batch `b` on; at most
    `n_batches` per item, `t` of them already used by `items[q]`): the
    same positions as `first_free_indexed` item by item, the items placed
    here counting as obstacles for the next (`placed[:n_placed]`). An item
    without a free candidate stays inactive. Returns (q, t, b, n_placed)
    where it stopped: q == len(items) when done, else the draws ran out.
    """
    n_drawn = draws.shape[0] // batch
    while q < items.shape[0]:
        j = items[q]
        while t < n_batches:
            if b == n_drawn:
                return q, t, b, n_placed
            candidates = draws[b * batch : (b + 1) * batch]
            b += 1
            t += 1
            # fmt: off
            c = first_free_indexed(
                candidates, clearance,
                robots, robot_mask, robot_radius, r_start, r_order, r_recent,
                item_pos, item_active, clearance, i_start, i_order,
                placed[:n_placed], segments, w_start, w_list, wall_margin,
                x0, y0, cs, gx, gy, robot_slack,
            )
            # fmt: on
            if c >= 0:
                item_pos[j, 0] = candidates[c, 0]
                item_pos[j, 1] = candidates[c, 1]
                item_active[j] = True
                placed[n_placed] = j
                n_placed += 1
                break
        q += 1
        t = 0
    return q, t, b, n_placed


@numba.njit(cache=True)
def _overlaps_linked(x, y, reach2, points, head, nxt, k, x0, y0, cs, gx, gy):
    """Whether a point of the cell lists within k cells lies closer than
    sqrt(reach2) to (x, y)."""
    cx, cy = _cell(x, y, x0, y0, cs, gx, gy)
    for yy in range(max(cy - k, 0), min(cy + k, gy - 1) + 1):
        for xx in range(max(cx - k, 0), min(cx + k, gx - 1) + 1):
            j = head[yy * gx + xx]
            while j >= 0:
                dx = points[j, 0] - x
                dy = points[j, 1] - y
                if dx * dx + dy * dy < reach2:
                    return True
                j = nxt[j]
    return False


@numba.njit(cache=True)
def first_free_linked(
    candidates, clearance,
    robots, robot_radius, r_head, r_next,
    items, item_reach, i_head, i_next,
    segments, w_start, w_list, wall_margin,
    x0, y0, cs, gx, gy,
):  # fmt: skip
    """`first_free` for set-up, where points are only ever added: robots
    and items are linked into per-cell lists (`link`) as they are placed,
    so each placement costs the same however many came before."""
    c2 = clearance * clearance
    rr = (clearance + robot_radius) ** 2
    ri = (clearance + item_reach) ** 2
    kr = int(math.ceil((clearance + robot_radius) / cs))
    ki = int(math.ceil((clearance + item_reach) / cs))
    local = clearance <= wall_margin
    for c in range(candidates.shape[0]):
        x = candidates[c, 0]
        y = candidates[c, 1]
        if not _walls_free(
            x, y, c2, segments, w_start, w_list, local, x0, y0, cs, gx, gy
        ):
            continue
        if _overlaps_linked(x, y, rr, robots, r_head, r_next, kr, x0, y0, cs, gx, gy):
            continue
        if _overlaps_linked(x, y, ri, items, i_head, i_next, ki, x0, y0, cs, gx, gy):
            continue
        return c
    return -1


@numba.njit(cache=True)
def link(points, i, head, nxt, x0, y0, cs, gx, gy):
    """Add point i to the list of its cell (for `first_free_linked`)."""
    cx, cy = _cell(points[i, 0], points[i, 1], x0, y0, cs, gx, gy)
    cell = cy * gx + cx
    nxt[i] = head[cell]
    head[cell] = i


@numba.njit(cache=True)
def first_free(
    candidates,
    clearance,
    robots,
    robot_radius,
    n_robots,
    items,
    item_mask,
    item_reach,
    segments,
):
    """Index of the first candidate whose disc of radius `clearance` overlaps
    no wall, none of the first `n_robots` robots and no masked item; -1 if none.
    """
    c2 = clearance * clearance
    rr = (clearance + robot_radius) ** 2
    ri = (clearance + item_reach) ** 2
    for c in range(candidates.shape[0]):
        x = candidates[c, 0]
        y = candidates[c, 1]
        free = True
        for s in range(segments.shape[0]):
            if _seg_dist2(x, y, segments, s) < c2:
                free = False
                break
        if free:
            for j in range(n_robots):
                dx = robots[j, 0] - x
                dy = robots[j, 1] - y
                if dx * dx + dy * dy < rr:
                    free = False
                    break
        if free:
            for j in range(items.shape[0]):
                if item_mask[j]:
                    dx = items[j, 0] - x
                    dy = items[j, 1] - y
                    if dx * dx + dy * dy < ri:
                        free = False
                        break
        if free:
            return c
    return -1


@numba.njit(cache=True)
def masked_contacts(on_item, mask):
    """(robots, items) for robots with `mask` whose `on_item` is >= 0."""
    count = 0
    for i in range(on_item.shape[0]):
        if on_item[i] >= 0 and mask[i]:
            count += 1
    robots = np.empty(count, np.int64)
    items = np.empty(count, np.int64)
    m = 0
    for i in range(on_item.shape[0]):
        if on_item[i] >= 0 and mask[i]:
            robots[m] = i
            items[m] = on_item[i]
            m += 1
    return robots, items


def brute_force_rays(
    pos, heading, radius, n_rays, ray_range, item_pos, item_radius, segments
):
    """Reference (slow, plain Python/NumPy) ray cast used by the tests."""
    n = len(pos)
    dist = np.full((N_LAYERS, n, n_rays), float(ray_range))
    hit = np.full((N_LAYERS, n, n_rays), -1, np.int64)
    for i in range(n):
        for k in range(n_rays):
            a = heading[i] + 2 * math.pi * k / n_rays
            u = np.array([math.cos(a), math.sin(a)])
            o = pos[i] + radius * u
            for s, (ax, ay, bx, by) in enumerate(segments):
                e = np.array([bx - ax, by - ay])
                denom = u[0] * e[1] - u[1] * e[0]
                if abs(denom) < 1e-12:
                    continue
                w = np.array([ax, ay]) - o
                t = (w[0] * e[1] - w[1] * e[0]) / denom
                q = (w[0] * u[1] - w[1] * u[0]) / denom
                if 0 <= q <= 1 and 0 <= t < dist[0, i, k]:
                    dist[0, i, k], hit[0, i, k] = t, s
            for layer, centres, r in ((1, pos, radius), (2, item_pos, item_radius)):
                for j, c in enumerate(centres):
                    if layer == 1 and j == i:
                        continue
                    # solve |o + t u - c| = r for the smallest t >= 0 (or inside)
                    w = o - c
                    b = w @ u
                    cc = w @ w - r * r
                    disc = b * b - cc
                    if disc <= 0:
                        continue
                    t0, t1 = -b - math.sqrt(disc), -b + math.sqrt(disc)
                    if t1 <= 0:
                        continue
                    t = max(t0, 0.0)
                    if t < dist[layer, i, k]:
                        dist[layer, i, k], hit[layer, i, k] = t, j
    return dist, hit
