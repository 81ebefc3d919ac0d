"""The world's numba kernels against brute force (hypothesis)."""

from __future__ import annotations

import contextlib
import math

import numba
import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from swarmkit import geometry as geo
from swarmkit.kernels import Kernel, Stage, compose

SIDE = 200.0
RADIUS, ITEM_R, RANGE = 6.0, 5.0, 20.0
CELL = 2 * RADIUS + RANGE


def _grid(points, mask=None, side=SIDE):
    mask = np.ones(len(points), bool) if mask is None else mask
    x0 = y0 = -CELL
    gx = gy = int(math.ceil(side / CELL)) + 2
    start, order = geo.build_grid(points.reshape(-1, 2), mask, x0, y0, CELL, gx, gy)
    return start, order, (x0, y0, CELL, gx, gy)


coords = st.floats(10, SIDE - 10, allow_nan=False)
points = st.lists(st.tuples(coords, coords), min_size=1, max_size=25)
segments = st.lists(st.tuples(coords, coords, coords, coords), min_size=0, max_size=5)


def _cast(pos, heading, items, segs, fused=False, side=SIDE, near_counts=False,
          layers=True, first_hit=False, lists=False, trig=None,
          wall_blocks=False, large=None, numbered=False):  # fmt: skip
    """The ray cast of every robot: by `cast_rays` on a grid built here, or
    (fused) as the fused pass runs it: the world's kernel, `geo.sense`.
    Without `layers` the per-layer arrays are empty (as a world keeps
    them); `first_hit` appends the first-hit indices to what is returned;
    `lists` fills near lists and casts as on a large grid (in grid order,
    or in index order with `numbered`) unless `large` is False, and
    `wall_blocks` reads the walls from blocks of cells as a large grid
    does; `near_counts` appends the near counts, nearest squared distances
    and lists."""
    large = lists if large is None else large
    segs = np.array(segs, np.float64).reshape(-1, 4)
    r_start, r_order, g = _grid(pos, side=side)
    i_start, i_order, _ = _grid(items, side=side)
    w_start, w_list = geo.cast_wall_cells(segs, *g, RADIUS + RANGE)
    if wall_blocks:
        k, (x0, y0, cs, gx, gy) = geo.WALL_BLOCK, g
        w_start, w_list = geo.wall_cells(
            segs, x0, y0, cs * k, -(-gx // k), -(-gy // k), RADIUS + RANGE
        )
    n = len(pos)
    dist = np.zeros((3, n if layers else 0, 8))
    hit = np.zeros((3, n if layers else 0, 8), np.int64)
    fd = np.zeros((n, 8))
    fl = np.zeros((n, 8), np.int8)
    fh = np.zeros((n, 8), np.int64)
    seen_by = np.zeros(n * 8, np.int64)
    seen = np.zeros(n * 8, np.int64)
    near = np.zeros((n, 3), np.int64)
    near_d2 = np.zeros((n, 3))
    near_ids = np.full((n, geo.NEAR_COLUMNS if lists else 0), -1, np.int64)
    trig = np.full((n, 3), np.nan) if trig is None else trig
    cos, sin = geo.ray_directions(8)
    if fused:
        out = _cast_fused(pos, heading, items, segs, i_start, i_order,
                          w_start, w_list, g, dist, hit, fd, fl, fh, seen_by,
                          seen, near, near_d2, near_ids, trig, large,
                          numbered)  # fmt: skip
        if near_counts:
            return (*out, near, near_d2, near_ids)
        return (*out, fh) if first_hit else out
    count = geo.cast_rays(
        pos,
        heading,
        RADIUS,
        cos,
        sin,
        RANGE,
        r_start,
        r_order,
        items,
        ITEM_R,
        i_start,
        i_order,
        segs,
        w_start,
        w_list,
        *g,
        dist,
        hit,
        fd,
        fl,
        fh,
        seen_by,
        seen,
        near,
        near_d2,
        near_ids,
        trig,
        large,
        numbered,
    )
    if near_counts:
        out = dist, hit, fd, fl, seen_by[:count], seen[:count], segs
        return (*out, near, near_d2, near_ids)
    out = dist, hit, fd, fl, seen_by[:count], seen[:count], segs
    return (*out, fh) if first_hit else out


def _cast_fused(pos, heading, items, segs, i_start, i_order, w_start, w_list, g,
                dist, hit, fd, fl, fh, seen_by, seen, near, near_d2, near_ids,
                trig, large, numbered):  # fmt: skip
    n = len(pos)
    r_start = np.zeros(g[3] * g[4] + 1, np.int64)
    r_order, r_cells = np.zeros(n, np.int64), np.zeros(n, np.int64)
    fresh, count = np.zeros(1, np.bool_), np.full(1, 99, np.int64)
    near_fresh = np.zeros(1, np.bool_)
    cos, sin = geo.ray_directions(8)
    cast = (pos, heading, RADIUS, cos, sin, RANGE, r_start, r_order, items, ITEM_R,
            i_start, i_order, segs, w_start, w_list, *g, dist, hit, fd, fl, fh,
            seen_by, seen, near, near_d2, near_ids, trig, large,
            numbered)  # fmt: skip
    kernel = Kernel(
        before=geo.sense,
        before_args=(pos, np.ones(n, bool), *g, r_start, r_order, r_cells, fresh,
                     near_fresh, count, cast),
    )  # fmt: skip
    fn, args = compose([Stage("world", (0, 0), kernel)])
    fn(n, np.zeros((n, 0)), np.zeros((n, 0)), *args)
    assert fresh[0] and near_fresh[0]
    m = count[0]
    return dist, hit, fd, fl, seen_by[:m], seen[:m], segs


@settings(max_examples=150, deadline=None)
@given(points, points, segments, st.lists(st.floats(-math.pi, math.pi), min_size=25))
def test_ray_cast_matches_brute_force(robots, items, segs, headings):
    # bodies never overlap in a world (placement and collisions prevent it)
    pos = _non_overlapping(robots, 2 * RADIUS + 1e-6)
    item_pos = _apart(_non_overlapping(items, 2 * ITEM_R), pos, RADIUS + ITEM_R + 1e-6)
    heading = np.array(headings[: len(pos)], np.float64)
    # a ray exactly tangent to a disc touches it in one point: whether that
    # counts is decided by the last bit of a cosine, so such cases say nothing
    assume(not _grazes(pos, heading, np.r_[item_pos, pos], ITEM_R, RADIUS))
    dist, hit, fd, fl, seen_by, seen, segs = _cast(pos, heading, item_pos, segs)
    ref_dist, ref_hit = geo.brute_force_rays(
        pos, heading, RADIUS, 8, RANGE, item_pos, ITEM_R, segs
    )
    np.testing.assert_allclose(dist, ref_dist, atol=1e-7)
    # ids agree wherever the hit is not a near-tie between two objects
    agree = (hit == ref_hit) | (np.abs(dist - ref_dist) < 1e-7)
    assert agree.all()
    # the first hit is the nearest layer's hit
    nearest = np.where(ref_hit >= 0, ref_dist, np.inf).min(axis=0)
    np.testing.assert_allclose(np.where(fl >= 0, fd, np.inf), nearest, atol=1e-7)
    # robot contacts are exactly the rays whose first hit is a robot
    rays = np.argwhere(fl == 1)
    assert sorted(zip(seen_by.tolist(), seen.tolist(), strict=True)) == sorted(
        (int(i), int(hit[1, i, k])) for i, k in rays
    )
    # the fused pass casts the same rays, bit for bit
    fused = _cast(pos, heading, item_pos, segs, fused=True)
    for a, b in zip(fused, (dist, hit, fd, fl, seen_by, seen, segs), strict=True):
        assert np.array_equal(a, b)


@settings(max_examples=60, deadline=None)
@given(points, points, segments, st.lists(st.floats(-math.pi, math.pi), min_size=25),
       st.booleans())  # fmt: skip
def test_first_hits_are_the_same_without_the_layers(robots, items, segs, headings,
                                                    fused):  # fmt: skip
    pos = np.array(robots, np.float64)  # overlaps and ties included
    item_pos = np.array(items, np.float64)
    heading = np.array(headings[: len(pos)], np.float64)
    full = _cast(pos, heading, item_pos, segs, fused=fused, first_hit=True)
    dist, hit, fd, fl, *_, fh = full
    # the first hit's index is that layer's hit
    layer = np.maximum(fl, 0).astype(np.int64)[None]
    expected = np.where(fl >= 0, np.take_along_axis(hit, layer, 0)[0], -1)
    assert np.array_equal(fh, expected)
    assert (fh >= 0).any() or (fl < 0).all()
    # a world that keeps no layers gets the same first hits and contacts
    bare = _cast(pos, heading, item_pos, segs, fused=fused, first_hit=True,
                 layers=False)  # fmt: skip
    assert bare[0].shape == (3, 0, 8) and bare[1].shape == (3, 0, 8)
    for a, b in zip(bare[2:], full[2:], strict=True):
        assert np.array_equal(a, b)


def _thesis_density(n, seed, walls):
    """n robots (random headings), 3n items and `walls` random segments at
    the thesis density (50 robots, 150 items in 1024 px squared); returns
    them and the arena side."""
    rng = np.random.default_rng(seed)
    side = 1024 * math.sqrt(n / 50)
    pos = rng.uniform(0, side, (n, 2))
    heading = rng.uniform(-math.pi, math.pi, n)
    items = rng.uniform(0, side, (3 * n, 2))
    segs = rng.uniform(0, side, (walls, 4))
    return pos, heading, items, segs, side


@settings(max_examples=12, deadline=None)
@given(st.integers(1, 10_000), st.integers(0, 2**32 - 1))
def test_the_fused_ray_cast_is_the_batch_cast_up_to_ten_thousand_robots(n, seed):
    # bodies may overlap here: both paths must agree on any input
    pos, heading, items, segs, side = _thesis_density(n, seed, max(1, n // 50))
    batch = _cast(pos, heading, items, segs, side=side, near_counts=True)
    fused = _cast(pos, heading, items, segs, fused=True, side=side, near_counts=True)
    for a, b in zip(fused, batch, strict=True):
        assert np.array_equal(a, b)
    # as on a large grid: near lists, robots cast in grid order
    listed = _cast(pos, heading, items, segs, fused=True, side=side,
                   near_counts=True, lists=True)  # fmt: skip
    for a, b in zip(listed[:-1], batch[:-1], strict=True):
        assert np.array_equal(a, b)
    # as on a small grid: the same lists, the robots cast in index order
    small = _cast(pos, heading, items, segs, fused=True, side=side,
                  near_counts=True, lists=True, large=False)  # fmt: skip
    for a, b in zip(small, listed, strict=True):
        assert np.array_equal(a, b)
    # as on a large grid whose robots are renumbered as they move: index order
    numbered = _cast(pos, heading, items, segs, fused=True, side=side,
                     near_counts=True, lists=True, numbered=True)  # fmt: skip
    for a, b in zip(numbered, listed, strict=True):
        assert np.array_equal(a, b)
    # and with the walls read from blocks of cells, as a large grid does
    blocks = _cast(pos, heading, items, segs, fused=True, side=side,
                   near_counts=True, lists=True, wall_blocks=True)  # fmt: skip
    for a, b in zip(blocks, listed, strict=True):
        assert np.array_equal(a, b)


@contextlib.contextmanager
def _numba_threads(count):
    """numba's parallel kernels on `count` threads, as before afterwards."""
    before = numba.get_num_threads()
    numba.set_num_threads(count)
    try:
        yield
    finally:
        numba.set_num_threads(before)


@settings(max_examples=4, deadline=None)
@given(
    st.integers(geo.CAST_THREADS_FROM, geo.CAST_THREADS_FROM + 3 * geo.CAST_CHUNK),
    st.integers(0, 2**32 - 1),
)
def test_the_large_grid_cast_is_the_same_on_one_thread_and_on_several(n, seed):
    # many chunks, the last one short: whichever thread casts a chunk, each
    # robot's results are its own rows
    pos, heading, items, segs, side = _thesis_density(n, seed, n // 1000)
    casts = []
    for count in (1, numba.get_num_threads()):
        for numbered in (False, True):  # in grid order, in index order
            with _numba_threads(count):
                casts.append(_cast(pos, heading, items, segs, side=side,
                                   near_counts=True, lists=True,
                                   numbered=numbered))  # fmt: skip
    for other in casts[1:]:
        for a, b in zip(casts[0], other, strict=True):
            assert np.array_equal(a, b)
    # and the chunked cast is the index-order one (but for its near lists)
    batch = _cast(pos, heading, items, segs, side=side, near_counts=True)
    for a, b in zip(casts[0][:-1], batch[:-1], strict=True):
        assert np.array_equal(a, b)


def _grazes(pos, heading, centres, item_r, robot_r, eps=1e-9) -> bool:
    """Whether some ray's line passes within `eps` of tangency to a disc."""
    angles = heading[:, None] + 2 * np.pi * np.arange(8) / 8
    d = np.stack([np.cos(angles), np.sin(angles)], -1)  # (N, 8, 2)
    rel = centres[None, None, :, :] - pos[:, None, None, :]  # (N, 1, M, 2)
    cross = np.abs(rel[..., 0] * d[:, :, None, 1] - rel[..., 1] * d[:, :, None, 0])
    radii = np.r_[np.full(len(centres) - len(pos), item_r), np.full(len(pos), robot_r)]
    return bool((np.abs(cross - radii) < eps).any())


def test_ray_hits_wall_at_known_distance():
    # a robot at (50, 50) facing +x, a vertical wall at x = 70: 14 px from
    # its edge; the 45-degree ray meets it at 20 * sqrt(2) - 6 > range
    pos = np.array([[50.0, 50.0]])
    dist, hit, fd, fl, *_ = _cast(
        pos, np.zeros(1), np.array([[150.0, 150.0]]), [(70.0, 0.0, 70.0, 100.0)]
    )
    assert math.isclose(dist[0, 0, 0], 70 - 50 - RADIUS)
    assert hit[0, 0, 0] == 0 and fl[0, 0] == 0
    assert (hit[0, 0, 1:] == -1).all() and (fl[0, 1:] == -1).all()
    assert (fd[0, 1:] == RANGE).all()


def _move(pos, heading, speed, turn, items, segs, near=None, item_r=ITEM_R,
          near_ids=None, trig=None, active=None, side=SIDE,
          large=True):  # fmt: skip
    """`move_robots` on grids built here (of an arena `side` wide); with
    `near` (the cast's counts and nearest squared distances at these
    positions) the move may use them, as after a step's sensing, and with
    `near_ids` (the cast's lists) read the lists, as on a large grid
    (prefetching) unless `large` is False. Every robot is active unless
    `active` says."""
    segs = np.array(segs, np.float64).reshape(-1, 4)
    r_start, r_order, g = _grid(pos, side=side)
    i_start, i_order, _ = _grid(items, side=side)
    w_start, w_list = geo.wall_cells(segs, *g, RADIUS + RANGE)
    n = len(pos)
    actual, collided = np.zeros(n), np.zeros(n, bool)
    on_item = np.zeros(n, np.int64)
    geo.move_robots(
        pos,
        heading,
        speed,
        turn,
        np.ones(len(pos), bool) if active is None else active,
        RADIUS,
        r_start,
        r_order,
        items,
        np.ones(len(items), bool),
        item_r,
        12.0,
        i_start,
        i_order,
        segs,
        w_start,
        w_list,
        *g,
        actual,
        collided,
        on_item,
        np.zeros((n, 3), np.int64) if near is None else near[0],
        np.zeros((n, 3)) if near is None else near[1],
        np.zeros((n, 0), np.int64) if near_ids is None else near_ids,
        np.array([near is not None]),
        2 * RADIUS + RANGE,
        RADIUS + RANGE + ITEM_R,
        np.full((n, 3), np.nan) if trig is None else trig,
        numba.get_num_threads() > 1,
        large,
    )
    return actual, collided, on_item


def _dist(a, b):
    """(len(a), len(b)) matrix of distances."""
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)


def _non_overlapping(raw, min_gap):
    kept = []
    for p in raw:
        if all(math.dist(p, q) >= min_gap for q in kept):
            kept.append(p)
    return np.array(kept, np.float64).reshape(-1, 2)


def _apart(items, robots, gap):
    """The items at least `gap` from every robot (one far away if none is)."""
    keep = [p for p in items if np.min(np.hypot(*(robots - p).T)) >= gap]
    return np.array(keep or [(-100.0, -100.0)], np.float64)


@settings(max_examples=150, deadline=None)
@given(
    points,
    st.lists(st.floats(-4, 4), min_size=25),
    st.lists(st.floats(-0.5, 0.5), min_size=25),
    points,
)
def test_moves_never_create_overlaps(raw, speeds, turns, raw_items):
    pos = _non_overlapping(raw, 2 * RADIUS)
    items = _apart(_non_overlapping(raw_items, 0), pos, RADIUS + ITEM_R)
    segs = [
        (0, 0, SIDE, 0),
        (SIDE, 0, SIDE, SIDE),
        (SIDE, SIDE, 0, SIDE),
        (0, SIDE, 0, 0),
    ]
    n = len(pos)
    heading = np.zeros(n)
    speed = np.array(speeds[:n])
    before = pos.copy()
    actual, collided, on_item = _move(
        pos, heading, speed, np.array(turns[:n]), items, segs
    )
    d = _dist(pos, pos)
    np.fill_diagonal(d, np.inf)
    assert (d >= 2 * RADIUS - 1e-9).all(), "robots overlap after the move"
    dr = _dist(pos, items)
    assert (dr >= RADIUS + ITEM_R - 1e-9).all(), "a robot overlaps an item"
    travelled = np.hypot(*(pos - before).T)
    np.testing.assert_allclose(travelled, np.abs(actual), atol=1e-9)
    assert (np.abs(actual) <= np.abs(speed) + 1e-12).all()
    assert (collided | np.isclose(actual, speed)).all()
    # footprint contacts are the items within 12 px of the final position
    for i in range(n):
        near = np.flatnonzero(dr[i] < 12.0)
        assert (on_item[i] in near) if len(near) else on_item[i] == -1


@settings(max_examples=100, deadline=None)
@given(
    points,
    points,
    segments,
    st.lists(st.floats(-12, 12), min_size=25),
    st.lists(st.floats(-0.5, 0.5), min_size=25),
    st.booleans(),
)
def test_a_move_after_sensing_skips_only_what_it_could_not_reach(
    raw, raw_items, segs, speeds, turns, solid
):
    # speeds up to 12 px/step: some robots are too fast for the cast's
    # counts to vouch for them and must scan the grid as before
    pos = _non_overlapping(raw, 2 * RADIUS)
    items = _apart(_non_overlapping(raw_items, 2 * 12.0), pos, RADIUS + ITEM_R)
    n = len(pos)
    heading = np.array(turns[:n]) * 6
    *_, near, near_d2, _ = _cast(pos, heading, items, segs, near_counts=True)
    *_, listed, listed_d2, ids = _cast(pos, heading, items, segs, near_counts=True,
                                       lists=True)  # fmt: skip
    assert np.array_equal(near, listed) and np.array_equal(near_d2, listed_d2)
    item_r = ITEM_R if solid else 0.0
    out = []
    # the grid scans, the scans skipped by the counts, and the near lists
    cast = (near, near_d2)
    for counts, lists in ((None, None), (cast, None), (cast, ids)):
        p, h = pos.copy(), heading.copy()
        moved = _move(p, h, np.array(speeds[:n]), np.array(turns[:n]), items,
                      segs, counts, item_r, lists)  # fmt: skip
        out.append((p, h, *moved))
    for full, skipping, listing in zip(*out, strict=True):
        np.testing.assert_array_equal(full, skipping)
        np.testing.assert_array_equal(full, listing)
    # the counts are what they say: other robots, items and walls in reach,
    # and the lists hold the first of them
    d = _dist(pos, pos)
    np.fill_diagonal(d, np.inf)
    robots = d <= 2 * RADIUS + RANGE
    near_items = _dist(pos, items) <= RADIUS + RANGE + ITEM_R
    assert (near[:, 0] == robots.sum(1)).all()
    assert (near[:, 1] == near_items.sum(1)).all()
    walls = np.array(segs, np.float64).reshape(-1, 4)
    wd = np.array([geo.point_segment_distance(pos, w) for w in walls]).T
    wd = wd.reshape(n, -1)
    assert (near[:, 2] == (wd <= RADIUS + RANGE + 1e-6).sum(1)).all()
    # and a squared distance to one of each: at most the nearest within
    # reach (inf: none), at least the nearest of all
    for k, (dd, within) in enumerate(((d, robots), (_dist(pos, items), near_items),
                                      (wd, wd <= RADIUS + RANGE + 1e-6))):  # fmt: skip
        in_reach = np.where(within, dd, np.inf).min(1, initial=np.inf) ** 2
        nearest = dd.min(1, initial=np.inf) ** 2
        assert (near_d2[:, k] <= in_reach * (1 + 1e-9) + 1e-9).all()
        assert (near_d2[:, k] >= nearest * (1 - 1e-9) - 1e-9).all()
    blocks = (
        (0, geo.NEAR_ROBOTS, robots),
        (geo.NEAR_ROBOTS, geo.NEAR_ITEMS, near_items),
    )
    for i in range(n):
        for (first, size, within), count in zip(blocks, near[i, :2], strict=True):
            held = set(ids[i, first : first + min(count, size)].tolist())
            assert held <= set(np.flatnonzero(within[i]).tolist())
            assert len(held) == min(count, size)


@settings(max_examples=3, deadline=None)
@given(
    st.integers(geo.MOVE_THREADS_FROM, geo.MOVE_THREADS_FROM + 3 * geo.MOVE_CHUNK),
    st.integers(0, 2**32 - 1),
)
def test_the_large_grid_move_on_threads_is_the_index_order_move(n, seed):
    # at the thesis density most robots are apart (their moves are shared
    # among the threads); a crowd in one corner, overlaps included, is not,
    # and its robots must move one after the other in index order
    pos, heading, items, segs, side = _thesis_density(n, seed, n // 1000)
    rng = np.random.default_rng(seed)
    crowd = rng.permutation(n)[: n // 10]
    pos[crowd] = rng.uniform(0, math.sqrt(len(crowd)) * 2.5 * RADIUS,
                             (len(crowd), 2))  # fmt: skip
    speed = rng.uniform(-4.0, 4.0, n)  # slow enough for the counts to vouch
    turn = rng.uniform(-0.5, 0.5, n)
    active = rng.random(n) > 0.05
    *_, near, near_d2, ids = _cast(pos, heading, items, segs, side=side,
                                   near_counts=True, lists=True)  # fmt: skip
    reach = 2 * RADIUS + abs(speed) + abs(speed).max()
    apart = ~active | (near_d2[:, 0] >= reach**2 * (1 + 1e-9))
    assert 0.5 * n < apart.sum() < n - len(crowd) // 2  # both parts move
    moves = []
    every, listed = numba.get_num_threads(), ((near, near_d2), ids)
    for count, (cast, lists) in ((1, (None, None)), (1, listed), (every, listed)):
        with _numba_threads(count):
            p, h = pos.copy(), heading.copy()
            moved = _move(p, h, speed, turn, items, segs, cast, ITEM_R, lists,
                          active=active, side=side)  # fmt: skip
        moves.append((p, h, *moved))
    for grid_scans, one_thread, on_threads in zip(*moves, strict=True):
        np.testing.assert_array_equal(grid_scans, one_thread)
        np.testing.assert_array_equal(grid_scans, on_threads)
    assert moves[0][3].any()  # collisions happened (the index order mattered)


def test_robots_out_of_the_casts_reach_still_collide_when_fast():
    # 34 px apart (the cast counts robots within 32), driving at each other
    # at 12 px/step: the second robot must still see the first and stop;
    # a robot at 25 px/step must still find the item it would run onto
    pos = np.array([[50.0, 100.0], [84.0, 100.0], [150.0, 60.0]])
    heading = np.array([0.0, math.pi, 0.0])
    items = np.array([[182.0, 60.0]])  # 32 px ahead of robot 2: out of reach
    *_, near, near_d2, ids = _cast(pos, heading, items, [], near_counts=True,
                                   lists=True)  # fmt: skip
    assert near.tolist() == [[0, 0, 0], [0, 0, 0], [0, 0, 0]]
    assert (near_d2[:, 0] >= 34.0**2 * (1 - 1e-12)).all()  # nothing nearer
    speed = np.array([12.0, 12.0, 25.0])
    cast = (near, near_d2)
    # the grid scans, the scans skipped by the counts, the lists on a large
    # grid and on a small one
    for counts, lists, large in ((None, None, True), (cast, None, True),
                                 (cast, ids, True), (cast, ids, False)):  # fmt: skip
        p = pos.copy()
        actual, collided, on_item = _move(p, heading.copy(), speed, np.zeros(3),
                                          items, [], counts, near_ids=lists,
                                          large=large)  # fmt: skip
        assert np.hypot(*(p[0] - p[1])) >= 2 * RADIUS
        assert collided.tolist() == [False, True, True]
        assert actual[2] == 0.0 and on_item[2] == -1  # 7 px, then 8: blocked


coordinate = st.floats(-200, 900, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(*[coordinate] * 4), max_size=8),
    st.tuples(st.integers(1, 30), st.integers(1, 30)),
    st.floats(0.5, 40),
    st.tuples(st.floats(-60, 60), st.floats(-60, 60)),
    st.floats(0, 80),
)
@example(
    [(130.0, 0.0, 1.2656139472612615, 0.0)], (1, 1), 1.2656139472612615, (0.0, 0.0), 0.0
)  # a segment end exactly a half diagonal away
def test_wall_cells_list_every_segment_near_each_cell_centre(
    segs, shape, cs, origin, margin
):
    """Each cell lists, in index order, exactly the segments within margin
    plus half a cell diagonal of its centre (every cell measured), give or
    take the slack `wall_cells` adds for rounding: a segment at exactly
    that distance (hypothesis found one) may be listed either way."""
    gx, gy = shape
    x0, y0 = origin
    start, flat = geo.wall_cells(segs, x0, y0, cs, gx, gy, margin)
    reach = margin + cs * math.sqrt(2) / 2
    for c in range(gx * gy):
        centre = np.array([[x0 + (c % gx + 0.5) * cs, y0 + (c // gx + 0.5) * cs]])
        d = [geo.point_segment_distance(centre, np.array(seg))[0] for seg in segs]
        listed = flat[start[c] : start[c + 1]].tolist()
        assert listed == sorted(set(listed))
        assert {s for s, ds in enumerate(d) if ds <= reach} <= set(listed)
        assert all(d[s] <= reach * (1 + 1e-9) + 1e-9 for s in listed)
    assert start[-1] == len(flat)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(*[coordinate] * 4), max_size=8),
    st.tuples(st.integers(1, 30), st.integers(1, 30)),
    st.floats(0.5, 40),
    st.floats(0, 80),
    st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=20),
)
def test_the_casts_wall_blocks_hold_every_segment_near_a_point_in_order(
    segs, shape, cs, margin, where
):
    """A point's block in `cast_wall_cells` lists, in index order, every
    segment within margin of the point (what the cast then keeps), as
    well as every segment its own cell in `wall_cells` lists."""
    gx, gy = shape
    x0 = y0 = 0.0
    start, flat = geo.wall_cells(segs, x0, y0, cs, gx, gy, margin)
    k = geo.WALL_BLOCK
    b_start, b_flat = geo.wall_cells(
        segs, x0, y0, cs * k, -(-gx // k), -(-gy // k), margin
    )  # what `cast_wall_cells` builds for a large grid
    for fx, fy in where:
        x, y = fx * gx * cs, fy * gy * cs
        cx, cy = geo._cell(x, y, x0, y0, cs, gx, gy)
        block = geo._wall_block(cx, cy, gx, k)
        listed = b_flat[b_start[block] : b_start[block + 1]].tolist()
        assert listed == sorted(set(listed))
        near = {
            s for s, seg in enumerate(segs)
            if geo.point_segment_distance(np.array([[x, y]]), np.array(seg))[0]
            <= margin
        }  # fmt: skip
        cell = cy * gx + cx
        assert near <= set(listed)
        assert set(flat[start[cell] : start[cell + 1]].tolist()) <= set(listed)


@settings(max_examples=100, deadline=None)
@given(points, points, st.floats(1, 90))
def test_pairs_within_matches_brute_force(a, b, radius):
    a = np.array(a, np.float64)
    b = np.array(b, np.float64)
    start, order, g = _grid(b)
    ia, ib = geo.pairs_within(
        a, np.ones(len(a), bool), b, start, order, radius, False, *g
    )
    d = _dist(a, b)
    expected = sorted(map(tuple, np.argwhere(d < radius).tolist()))
    assert sorted(zip(ia.tolist(), ib.tolist(), strict=True)) == expected


@settings(max_examples=100, deadline=None)
@given(points, points, st.floats(1, 30))
def test_first_free_is_free_and_first(candidates, robots, clearance):
    c = np.array(candidates, np.float64)
    r = np.array(robots, np.float64)
    segs = np.array([[0, 0, SIDE, 0]], np.float64)
    items = np.zeros((0, 2))
    k = geo.first_free(
        c, clearance, r, RADIUS, len(r), items, np.zeros(0, bool), 0.0, segs
    )
    free = [
        np.min(np.hypot(*(r - p).T)) >= clearance + RADIUS and p[1] >= clearance
        for p in c
    ]
    assert k == (free.index(True) if any(free) else -1)


@settings(max_examples=150, deadline=None)
@given(
    points, points, points, segments, st.floats(1, 40), st.floats(0, 40),
    st.integers(0, 25), st.integers(0, 25), st.integers(0, 2**32 - 1),
    st.floats(0, 30),
)  # fmt: skip
def test_placement_through_the_grids_matches_brute_force(
    candidates,
    robots,
    items,
    segs,
    clearance,
    item_reach,
    r_split,
    i_split,
    seed,
    slack,
):
    """The grid lookup gives `first_free`'s answer, whatever part of the
    robots and items is in the grid and whatever part is `recent`, for any
    reach (stencils wider than one cell included) and walls near or far,
    and with robots moved by up to `slack` since their grid was built."""
    c = np.array(candidates, np.float64)
    built = np.array(robots, np.float64)  # where the robots were for the grid
    it = np.array(items, np.float64)
    walls = np.array(segs, np.float64).reshape(-1, 4)
    rng = np.random.default_rng(seed)
    angle = rng.uniform(-math.pi, math.pi, len(built))
    step = slack * rng.random(len(built))
    r = built + np.c_[step * np.cos(angle), step * np.sin(angle)]  # where now
    r_mask, i_mask = rng.random(len(r)) < 0.8, rng.random(len(it)) < 0.7
    margin = RADIUS + RANGE
    w_start, w_list = geo.wall_cells(walls, *_grid(r)[2], margin)

    def index(pts, mask, split, grid_pts=None):  # first `split` in the grid
        in_grid = mask & (np.arange(len(pts)) < split)
        start, order, _ = _grid(pts if grid_pts is None else grid_pts, in_grid)
        return start, order, np.arange(min(split, len(pts)), len(pts), dtype=np.int64)

    got = geo.first_free_indexed(
        c, clearance,
        r, r_mask, RADIUS, *index(r, r_mask, r_split, built),
        it, i_mask, item_reach, *index(it, i_mask, i_split),
        walls, w_start, w_list, margin, *_grid(r)[2], slack,
    )  # fmt: skip
    expected = geo.first_free(
        c, clearance, r[r_mask], RADIUS, int(r_mask.sum()), it, i_mask, item_reach,
        walls,
    )  # fmt: skip
    assert got == expected


def test_placement_finds_a_robot_that_moved_out_of_its_grid_cell():
    # the grid holds the robot 60 px to the right; it has since driven to
    # 10 px from the candidate: only a search widened by the slack finds it
    candidate = np.array([[50.0, 50.0]])
    built, now = np.array([[110.0, 50.0]]), np.array([[60.0, 50.0]])
    start, order, g = _grid(built)
    none = np.zeros(0, np.int64)
    walls = np.zeros((0, 4))
    w_start, w_list = geo.wall_cells(walls, *g, RADIUS + RANGE)
    no_items = np.zeros((0, 2))
    i_start, i_order, _ = _grid(no_items)

    def first(slack):
        return geo.first_free_indexed(
            candidate, 10.0, now, np.ones(1, bool), RADIUS, start, order, none,
            no_items, np.zeros(0, bool), 0.0, i_start, i_order, none,
            walls, w_start, w_list, RADIUS + RANGE, *g, slack,
        )  # fmt: skip

    assert first(50.0) == -1  # taken
    assert first(0.0) == 0  # what a stale grid without slack would say


def test_set_up_places_robots_and_items_where_brute_force_would():
    """Set-up through the cell lists gives the positions the brute-force
    search (`first_free` over everything placed so far) gives."""
    from swarmkit import testing

    world = testing.build_run(testing.small_scenario(robot__count=30)).world
    state = world.rng.bit_generator.state
    world.item_active[:] = False
    world.reset()
    rng = np.random.default_rng()
    rng.bit_generator.state = state
    rng.uniform(-math.pi, math.pi, world.n)  # the headings come first
    segs = world._segments
    pos, items = np.zeros_like(world.pos), np.zeros_like(world.item_pos)
    active = np.zeros(len(items), bool)

    def place(clearance, n_robots, reach):
        while True:
            c = world.sample_points(world.placement_batch, rng)
            k = geo.first_free(c, clearance, pos, world.radius, n_robots,
                               items, active, reach, segs)  # fmt: skip
            if k >= 0:
                return c[k]

    for i in range(world.n):
        pos[i] = place(world.radius, i, 0.0)
    clearance = max(world.item_radius, world.item_footprint)
    for j in range(len(items)):
        items[j] = place(clearance, world.n, clearance)
        active[j] = True
    assert np.array_equal(world.pos, pos)
    assert np.array_equal(world.item_pos, items)


def test_the_little_environment_layout_has_thick_walls_and_a_frame():
    from swarmkit_plugins.arena import LITTLE_ENVIRONMENT, little_environment

    walls = little_environment(1024, 1024)
    assert len(walls) == 4 + 4 * len(LITTLE_ENVIRONMENT) == 76
    frame = walls[:4]
    assert frame.min() == 12 and frame.max() == 1012  # the 6 px frame, x 2
    for k, (x1, y1, x2, y2, width) in enumerate(LITTLE_ENVIRONMENT):
        sides = walls[4 + 4 * k : 8 + 4 * k]
        # the two long sides are the centreline moved by half the width, x 2
        mid = np.array([x1 + x2, y1 + y2]) / 2 * 2
        d = [geo.point_segment_distance(mid[None], s)[0] for s in sides[[0, 2]]]
        assert np.allclose(d, width)  # half the width x 2, each side
        length = np.hypot(x2 - x1, y2 - y1) * 2
        assert np.isclose(np.hypot(*(sides[0, 2:] - sides[0, :2])), length)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 12), st.integers(1, 4))
def test_replacing_collected_items_in_one_call_is_placing_them_one_by_one(
    seed, k, batch
):
    # a crowded arena (small batches, few tries) so batches fail and some
    # items find no place: the same places, and the generator in step
    from swarmkit import testing
    from swarmkit_plugins.arena import RectangularArena

    scenario = testing.small_scenario(
        robot__count=10, world__items__count=22, scenario__seed=seed % 1000
    )
    with pytest.MonkeyPatch.context() as m:  # candidates from sample_points
        m.setattr(RectangularArena, "placement_box", lambda self: None)
        world = testing.build_run(scenario).world
    world.placement_batch = batch
    world.max_placement_tries = 3 * batch
    rng = np.random.default_rng(seed)
    world.pos += rng.uniform(-3, 3, world.pos.shape)  # robots moved: stale grid
    world._r_fresh[0] = False
    taken = rng.choice(len(world.item_pos), size=k, replace=False)
    world.item_active[taken] = False
    before = (world.item_pos.copy(), world.item_active.copy(),
              world.rng.bit_generator.state)  # fmt: skip

    world._replace_items(taken)
    batched = (world.item_pos.copy(), world.item_active.copy(),
               world.rng.bit_generator.state)  # fmt: skip

    world.item_pos[:], world.item_active[:] = before[0], before[1]
    world.rng.bit_generator.state = before[2]
    world._robots_grid()
    robots = (world._all, world._r_start, world._r_order, np.zeros(0, np.int64))
    placed = []
    for j in taken:  # the placement of one item at a time, as it was
        index = (world.item_active, world._i_start, world._i_order,
                 np.array(placed, np.int64))  # fmt: skip
        if world._place_item(int(j), robots, index):
            placed.append(int(j))
    assert np.array_equal(world.item_pos, batched[0])
    assert np.array_equal(world.item_active, batched[1])
    assert world.rng.bit_generator.state == batched[2]


def test_a_crowded_robot_whose_lists_overflow_scans_the_grid():
    """More robots or walls near a robot than its list holds: the move must
    not trust the list (the robot ahead may be one left out)."""
    centre = np.array([[100.0, 130.0]])
    inner = [(100 + 14 * math.cos(a), 130 + 14 * math.sin(a))
             for a in 2 * math.pi * np.arange(7) / 7]  # fmt: skip
    outer = [(100 + 28 * math.cos(a), 130 + 28 * math.sin(a))
             for a in 2 * math.pi * (np.arange(14) + 0.5) / 14]  # fmt: skip
    pos = np.r_[centre, inner, outer]
    n = len(pos)
    items = np.array([[-100.0, -100.0]])
    # a box of five walls around a lone robot, 8 px away: more than the 4 listed
    lone = np.array([[100.0, 40.0]])
    walls = [(92, 20, 92, 60), (108, 20, 108, 60), (80, 32, 120, 32),
             (80, 48, 120, 48), (80, 50, 120, 50)]  # fmt: skip
    pos = np.r_[pos, lone]
    for turn_to in range(7):
        heading = np.zeros(n + 1)
        heading[0] = 2 * math.pi * turn_to / 7
        *_, near, near_d2, ids = _cast(pos, heading, items, walls, near_counts=True,
                                       lists=True)  # fmt: skip
        assert near[0, 0] == 21 > geo.NEAR_ROBOTS
        assert near[n, 2] == 5 > geo.NEAR_WALLS
        speed = np.zeros(n + 1)
        speed[0] = speed[n] = 4.0
        out = []
        for counts, lists in ((None, None), ((near, near_d2), ids)):
            p = pos.copy()
            moved = _move(p, heading.copy(), speed, np.zeros(n + 1), items, walls,
                          counts, near_ids=lists)  # fmt: skip
            out.append((p, *moved))
        for a, b in zip(*out, strict=True):
            np.testing.assert_array_equal(a, b)
        assert out[0][2][0] and out[0][2][n]  # both blocked, by a robot, a wall


def _grid_arrays(g, n):
    """Empty (start, order, cells) for a grid `g` of n points."""
    return (np.zeros(g[3] * g[4] + 1, np.int64), np.zeros(n, np.int64),
            np.zeros(n, np.int64))  # fmt: skip


def _assert_rebuilt(pos, mask, g, total, start, order, cells):
    """The updated grid arrays are those `fill_grid` builds from scratch."""
    ref_start, ref_order, ref_cells = _grid_arrays(g, len(pos))
    ref_total = geo.fill_grid(pos, mask, *g, ref_start, ref_order, ref_cells)
    assert total == ref_total == int(mask.sum())
    assert np.array_equal(start, ref_start)
    assert np.array_equal(order[:total], ref_order[:total])
    assert np.array_equal(cells, ref_cells)


@settings(max_examples=300, deadline=None)
@given(points, st.integers(0, 2**32 - 1), st.integers(1, 25), st.booleans())
def test_a_grid_updated_for_a_few_points_is_the_grid_rebuilt(raw, seed, k, few):
    """Moving points between cells (masked out: past the last cell) leaves
    the arrays `fill_grid` builds from scratch, whether the update moves
    them one by one (a few points) or rebuilds (many)."""
    pos = np.array(raw, np.float64)
    n = len(pos)
    rng = np.random.default_rng(seed)
    mask = rng.random(n) < 0.8
    g = _grid(pos)[2]
    start, order, cells = _grid_arrays(g, n)
    geo.fill_grid(pos, mask, *g, start, order, cells)
    changed = rng.integers(0, n, 3 if few else k)  # repeats included
    pos[changed] = rng.uniform(0, SIDE, (len(changed), 2))
    mask[changed] = rng.random(len(changed)) < 0.7
    total = geo.update_grid(pos, mask, changed, *g, start, order, cells)
    _assert_rebuilt(pos, mask, g, total, start, order, cells)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 400), st.integers(0, 2**32 - 1), st.integers(1, 60),
       st.sampled_from([1.0, 0.25, 0.02]), st.booleans())  # fmt: skip
def test_merged_moves_leave_the_grid_rebuilt(n, seed, k, spread, big):
    """`update_grid`'s merge of many moves (`_merge_moves`: every entry out
    and in, the cell starts shifted) leaves what `fill_grid` builds, with
    points masked in and out, repeats, moves within one cell, crowded
    cells (small `spread`) and moves that cancel out."""
    rng = np.random.default_rng(seed)
    side = 2000.0 if big else SIDE
    pos = rng.uniform(0, side * spread, (n, 2))
    mask = rng.random(n) < 0.8
    g = _grid(pos, side=side)[2]
    start, order, cells = _grid_arrays(g, n)
    geo.fill_grid(pos, mask, *g, start, order, cells)
    changed = rng.integers(0, n, k)  # repeats included
    swap = rng.permutation(changed)  # some points take others' places
    pos[changed] = np.where(rng.random((k, 1)) < 0.3, pos[swap],
                            rng.uniform(0, side * spread, (k, 2)))  # fmt: skip
    mask[changed] = rng.random(k) < 0.8
    total = geo._merge_moves(pos, mask, changed, *g, start, order, cells)
    _assert_rebuilt(pos, mask, g, total, start, order, cells)


@settings(max_examples=100, deadline=None)
@given(points, points, segments, st.lists(st.floats(-4, 4), min_size=25),
       st.lists(st.floats(-0.5, 0.5), min_size=25),
       st.integers(0, 2**32 - 1))  # fmt: skip
def test_the_cast_after_a_move_reuses_its_cos_and_sin_exactly(
    raw, raw_items, segs, speeds, turns, seed
):
    pos = _non_overlapping(raw, 2 * RADIUS)
    items = _apart(_non_overlapping(raw_items, 2 * 12.0), pos, RADIUS + ITEM_R)
    n = len(pos)
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-math.pi, math.pi, n)
    trig = np.full((n, 3), np.nan)
    _move(pos, heading, np.array(speeds[:n]), np.array(turns[:n]), items, segs,
          trig=trig)  # fmt: skip
    assert np.array_equal(trig[:, 0], heading)  # every robot turned
    heading[: n // 2] += 0.25  # some headings changed since: not reused
    reused = _cast(pos, heading, items, segs, first_hit=True, trig=trig)
    fresh = _cast(pos, heading, items, segs, first_hit=True)
    for a, b in zip(reused, fresh, strict=True):
        assert np.array_equal(a, b)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 12),
    st.sampled_from([1, 2, 4]),
    st.sampled_from([64, 96, 4096]),
)
def test_placing_from_uniforms_drawn_ahead_is_placing_from_sample_points(
    seed, k, batch, uniforms
):
    """A world with a placement box draws its placement uniforms ahead, in
    buffers of `uniforms` (small ones run out mid-placement); it places
    collected items where a world drawing from `sample_points` does, in a
    crowded arena where batches fail and some items find no place."""
    import swarmkit.world as world_module
    from swarmkit import testing
    from swarmkit_plugins.arena import RectangularArena

    scenario = testing.small_scenario(
        robot__count=10, world__items__count=22, scenario__seed=seed % 1000
    )
    with pytest.MonkeyPatch.context() as m:
        m.setattr(world_module, "UNIFORMS", uniforms)
        boxed = testing.build_run(scenario).world
        m.setattr(RectangularArena, "placement_box", lambda self: None)
        sampled = testing.build_run(scenario).world
        assert boxed._uniform_region is not None and sampled._uniform_region is None
        rng = np.random.default_rng(seed)
        shift = rng.uniform(-3, 3, boxed.pos.shape)  # robots moved: stale grid
        for _ in range(3):
            taken = rng.choice(len(boxed.item_pos), size=k, replace=False)
            for world in (boxed, sampled):
                world.placement_batch = batch
                world.max_placement_tries = 3 * batch
                world.pos += shift
                world._r_fresh[0] = False
                world.remove_items(taken[world.item_active[taken]])
            assert np.array_equal(boxed.item_pos, sampled.item_pos)
            assert np.array_equal(boxed.item_active, sampled.item_active)
            assert np.array_equal(boxed._i_order, sampled._i_order)


@settings(max_examples=30, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 12),
    st.sampled_from([2, 4]),
    st.sampled_from([36, 100]),
)
def test_uniforms_drawn_ahead_in_several_blocks_are_one_block_at_a_time(
    seed, k, batch, uniforms
):
    """Blocks of `uniforms` whose last few, too few for a batch, are
    skipped: a world that draws up to 16 blocks ahead (placement then runs
    on from one block into the next) places collected items where a world
    drawing one block at a time (placement stops, the block is drawn anew)
    does, in a crowded arena where batches fail."""
    import swarmkit.world as world_module
    from swarmkit import testing

    scenario = testing.small_scenario(
        robot__count=10, world__items__count=22, scenario__seed=seed % 1000
    )
    worlds = []
    with pytest.MonkeyPatch.context() as m:
        m.setattr(world_module, "UNIFORMS", uniforms)
        for blocks in (16, 1):
            m.setattr(world_module, "UNIFORM_BLOCKS", blocks)
            worlds.append(testing.build_run(scenario).world)
        ahead, one = worlds
        rng = np.random.default_rng(seed)
        for _ in range(3):
            taken = rng.choice(len(ahead.item_pos), size=k, replace=False)
            for world in worlds:
                world.placement_batch = batch
                world.max_placement_tries = 6 * batch
                world.remove_items(taken[world.item_active[taken]])
            assert np.array_equal(ahead.item_pos, one.item_pos)
            assert np.array_equal(ahead.item_active, one.item_active)
        assert ahead._u_end[0] > uniforms and one._u_end[0] == uniforms


def _placed(monkeypatch, numbered: bool, by_index: bool = False):
    from swarmkit import World, testing
    from swarmkit_plugins.foraging import ItemCollection

    monkeypatch.setattr(geo, "LARGE_GRID_CELLS", 0)  # this small grid is large
    monkeypatch.setattr(World, "numbers_in_grid_order", numbered)
    monkeypatch.setattr(ItemCollection, "robots_by_index", by_index)
    data = testing.small_scenario(
        robot__count=40, world__items__count=60, world__width=400, world__height=400
    )
    data["world"]["items"]["colours"] = 3
    return testing.build_run(data).world


def _cells(world, points):
    g = world._grid_args()
    return np.array([(lambda cx, cy: cy * world._gx + cx)(*geo._cell(x, y, *g))
                     for x, y in points])  # fmt: skip


def test_a_large_grid_numbers_robots_and_items_in_grid_order(monkeypatch):
    """On a large grid the places drawn go to the robots in grid order, and
    to each colour's items in grid order; the places, headings and colours
    are those drawn without the numbering."""
    drawn = _placed(monkeypatch, numbered=False)
    world = _placed(monkeypatch, numbered=True)
    assert np.all(np.diff(_cells(world, world.pos)) >= 0)
    assert not np.all(np.diff(_cells(drawn, drawn.pos)) >= 0)
    assert np.array_equal(np.unique(world.pos, axis=0), np.unique(drawn.pos, axis=0))
    assert np.array_equal(world.heading, drawn.heading)
    assert np.array_equal(world.item_colour, drawn.item_colour)
    for c in range(3):
        mine = world.item_colour == c
        assert np.all(np.diff(_cells(world, world.item_pos[mine])) >= 0)
        assert np.array_equal(
            np.unique(world.item_pos[mine], axis=0),
            np.unique(drawn.item_pos[mine], axis=0),
        )
    # the grids were rebuilt for the new numbering
    assert np.array_equal(world._r_order, np.arange(world.n))
    assert np.array_equal(world._r_cells, _cells(world, world.pos))


def test_a_component_that_treats_robots_by_index_keeps_the_drawn_order(
    monkeypatch,
):
    drawn = _placed(monkeypatch, numbered=False)
    world = _placed(monkeypatch, numbered=True, by_index=True)
    assert not world.numbers_in_grid_order
    assert np.array_equal(world.pos, drawn.pos)
    assert np.array_equal(world.item_pos, drawn.item_pos)
