"""Strategy events by step and in batches (`swarmkit.components.by_step`,
`batched`): the same rows either way."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmkit.components import Births, Evaluations, StrategyEvents, batched, by_step


def _step_events(step: int, n_births: int, n_ended: int, first_id: int):
    births = evaluations = None
    if n_births:
        ids = np.arange(first_id, first_id + n_births)
        births = Births(ids, ids % 7, tuple((int(i) - 1,) for i in ids),
                        tuple(np.full(3, float(i)) for i in ids), step,
                        parent_fitness=ids * 0.5)  # fmt: skip
    if n_ended:
        robots = np.arange(n_ended)
        evaluations = Evaluations(robots, robots + step, robots + 100 * step,
                                  robots * 1.5, step)  # fmt: skip
    loaded = None if births is None else births.robots
    return step, StrategyEvents(births=births, evaluations=evaluations, loaded=loaded)


steps_events = st.lists(
    st.tuples(st.integers(1, 4), st.integers(0, 3), st.integers(0, 3)),
    min_size=1, max_size=12,
).map(lambda rows: _build(rows)).filter(bool)  # fmt: skip


def _build(rows):
    out, step, gid = [], 0, 0
    for gap, nb, ne in rows:
        step += gap
        if nb or ne:
            out.append(_step_events(step, nb, ne, gid))
            gid += nb
    return out


def _rows(events):
    """Every birth and evaluation as plain tuples, with its step."""
    births, ended = [], []
    for step, ev in events:
        b, e = ev.births, ev.evaluations
        if b is not None:
            steps = b.steps if b.steps is not None else [step] * len(b.ids)
            for k in range(len(b.ids)):
                births.append((int(steps[k]), int(b.ids[k]), int(b.robots[k]),
                               b.parents[k], tuple(b.genomes[k]),
                               float(b.parent_fitness[k])))  # fmt: skip
        if e is not None:
            steps = e.steps if e.steps is not None else [step] * len(e.robots)
            for k in range(len(e.robots)):
                ended.append((int(steps[k]), int(e.robots[k]), int(e.generations[k]),
                              int(e.genome_ids[k]), float(e.fitness[k])))  # fmt: skip
    return births, ended


@settings(max_examples=60, deadline=None)
@given(steps_events)
def test_a_batch_holds_every_row_and_splits_back_into_the_steps(events):
    batch = batched(events)
    assert _rows([(events[-1][0], batch)]) == _rows(events)
    if batch.births is not None:
        assert batch.births.step == max(s for s, _ in events)
    split = by_step([(events[-1][0], batch)])
    assert _rows(split) == _rows(events)
    assert [s for s, _ in split] == [s for s, _ in events]  # one per step, in order
    for step, ev in split:  # per-step records carry no steps, their own step
        for record in (ev.births, ev.evaluations):
            assert record is None or (record.steps is None and record.step == step)


def test_rows_out_of_step_order_are_sorted_in_a_batch():
    late, early = _step_events(9, 2, 1, 0), _step_events(3, 1, 2, 2)
    batch = batched([late, early])
    assert batch.births.steps.tolist() == [3, 9, 9]
    assert batch.evaluations.steps.tolist() == [3, 3, 9]
    assert batch.births.ids.tolist() == [2, 0, 1]


def test_events_without_steps_pass_through_by_step_unchanged():
    events = [_step_events(2, 1, 0, 0), _step_events(5, 0, 2, 1)]
    assert by_step(events) == events
