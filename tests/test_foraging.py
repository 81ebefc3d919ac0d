"""Collaborative foraging (thesis ch. 6, notes §2): the collection rule, the
LED colours, the 105-weight layout, the circular arena, task measures."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarmkit
from swarmkit import testing
from swarmkit.experiment import run_experiment
from swarmkit.report import write_report
from swarmkit.scenario import load_scenario
from swarmkit_plugins.led import NULL_COLOUR, colour_index, colour_value
from swarmkit_plugins.rays import _foraging_robot, _foraging_shifted

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "collaborative-foraging.toml"


def small(**over):
    """The ch. 6 scenario shrunk: 6 robots, 1 item per colour, a small disc."""
    sc = load_scenario(SCENARIO).to_dict()
    sc.pop("sweep")
    sc["robot"]["count"] = 6
    sc["world"].update(size=300.0, radius=140.0)
    sc["world"]["items"]["count"] = 8
    sc["scenario"]["steps"] = 300
    for key, value in over.items():
        from swarmkit.scenario import set_dotted

        set_dotted(sc, key, value, "test")
    return sc


def around_item(run, item, robots, led):
    """Put `robots` on `item`'s footprint (11.5 px away), others far off."""
    w = run.world
    centre = w.item_pos[item]
    for i in range(w.n):
        w.pos[i] = (-1000.0 - 50 * i, -1000.0)
    for j, r in enumerate(robots):
        a = 2 * math.pi * j / max(len(robots), 1)
        w.pos[r] = centre + 11.5 * np.array([math.cos(a), math.sin(a)])
    w.robot_state["led"][:] = led
    w.sense()
    w.move(np.zeros(w.n, bool))  # nobody moves; footprints are found
    return run.task.step(w, np.ones(w.n, bool))


@pytest.fixture
def run():
    return testing.build_run(small())


def colour_of(run, item):
    return int(run.world.item_colour[item])


def test_one_robot_never_collects(run):
    c = colour_of(run, 3)
    rewards = around_item(run, 3, [0], [c] * 6)
    assert rewards.sum() == 0 and run.task.total == 0


def test_two_matching_robots_share_one_point(run):
    c = colour_of(run, 3)
    before = run.world.item_pos[3].copy()
    rewards = around_item(run, 3, [0, 1], [c] * 6)
    assert rewards.tolist() == [0.5, 0.5, 0, 0, 0, 0]
    assert run.task.total == 1
    assert not np.array_equal(run.world.item_pos[3], before)  # respawned
    assert run.world.item_colour[3] == c  # with the same colour


def test_a_mismatching_robot_neither_blocks_nor_shares(run):
    c = colour_of(run, 3)
    led = [c, c, (c + 1) % 8, c, c, c]
    rewards = around_item(run, 3, [0, 1, 2], led)
    assert rewards.tolist() == [0.5, 0.5, 0, 0, 0, 0]


def test_two_with_one_mismatching_do_not_collect(run):
    c = colour_of(run, 3)
    rewards = around_item(run, 3, [0, 1], [c, (c + 2) % 8, c, c, c, c])
    assert rewards.sum() == 0 and run.task.total == 0


def test_three_matching_share_a_third_each(run):
    c = colour_of(run, 3)
    rewards = around_item(run, 3, [0, 1, 2], [c] * 6)
    np.testing.assert_allclose(rewards[:3], 1 / 3)
    assert rewards[3:].sum() == 0


def test_wrong_colour_only(run):
    c = colour_of(run, 3)
    rewards = around_item(run, 3, [0, 1, 2], [(c + 4) % 8] * 6)
    assert rewards.sum() == 0
    sample = run.task.sample()
    assert sample["possible_ratio"] == pytest.approx(1 / 8)  # 1 of 8 items possible
    assert sample["efficiency"] == 0 and sample["items_collected"] == 0


def test_led_discretisation_edges():
    o = np.array([-1.0, -0.75 - 1e-12, -0.75, -0.0001, 0.0, 0.7499, 0.75, 0.999, 1.0])
    idx = colour_index(o[:, None], 8)
    assert idx.tolist() == [0, 0, 1, 3, 4, 6, 7, 7, 7]  # +1.0 clamped to the top bin
    legacy = colour_index(o[:, None], 8, legacy_null=True)
    assert legacy[-1] == NULL_COLOUR and legacy[:-1].tolist() == idx[:-1].tolist()
    assert colour_value(np.arange(8), 8).tolist() == [k / 4 - 1 for k in range(8)]
    outputs = np.zeros((2, 8))
    outputs[0, 5] = 1.0
    outputs[1, 2] = 0.3
    assert colour_index(outputs, 8, "argmax").tolist() == [5, 2]
    tied = np.ones((4000, 8))  # saturated outputs: every colour ties
    picks = colour_index(tied, 8, "argmax", rng=np.random.default_rng(0))
    counts = np.bincount(picks, minlength=8)
    assert counts.min() > 400  # random tie-breaks, not always colour 0


def test_chapter_six_layout_has_105_weights(run):
    assert run.sensors[0].width == 35
    assert [a.width for a in run.actuators] == [2, 1]
    assert run.controller.genome_size == 105


def test_input_layout_fixed_and_legacy():
    for legacy in (False, True):
        run = testing.build_run(small(**{"sensors.0.legacy_layout": legacy}))
        w = run.world
        w.ray_first_layer[:] = -1
        w.ray_first_dist[:] = w.ray_range
        w.ray_first_layer[0, 1] = 2  # ray 1 of robot 0 sees item 5 at 10 px
        w.ray_first_dist[0, 1] = 10.0
        w.ray_first_hit[0, 1] = 5
        w.ray_first_layer[0, 3] = 0  # ray 3 sees a wall at 5 px
        w.ray_first_dist[0, 3] = 5.0
        out = np.full((w.n, 35), np.nan)
        run.sensors[0].read(w, out)
        row = out[0]
        value = w.item_colour[5] / 4 - 1
        if not legacy:
            assert row[4 + 1] == 0.5 and row[4 + 2] == value  # ray 1: item, colour
            assert row[12] == 0.75  # ray 3: wall proximity 1 - 5/20
            assert row[32:].tolist() == [1.0, 0.0, 0.0]  # bias, L, R
        else:
            # rays without an item skip their colour slot (3 slots, not 4):
            # ray 1 starts at 3, ray 3 at 3 + 4 + 3
            assert row[3 + 1] == 0.5 and row[3 + 2] == value
            assert row[3 + 4 + 3] == 0.75
            assert row[8 * 3 + 1 : 8 * 3 + 4].tolist() == [1.0, 0.0, 0.0]
            assert (row[8 * 3 + 4 :] == 0).all()


@settings(max_examples=100, deadline=None)
@given(st.data(), st.integers(1, 12), st.integers(1, 5))
def test_the_fixed_layout_is_the_shifted_one_without_skipping(data, rays, colours):
    """The branch-free fixed layout gives exactly the values of the
    one-after-another writer (`legacy = false`), for any first hits."""
    items = 6
    layer = np.array(data.draw(st.lists(st.integers(-1, 2), min_size=rays,
                                        max_size=rays)), np.int64)  # fmt: skip
    dist = np.array(data.draw(st.lists(st.floats(0, 20), min_size=rays,
                                       max_size=rays)))  # fmt: skip
    hit = np.where(layer == 2, data.draw(st.integers(0, items - 1)), -1)
    colour = np.arange(items, dtype=np.int64) % colours
    values = 2.0 * np.arange(colours) / colours - 1.0
    speed, turn = np.array([3.0]), np.array([-0.25])
    got = np.full(4 * rays + 3, np.nan)
    _foraging_robot(0, got, dist[None], layer[None], hit[None], colour, values, 20.0,
                    speed, turn, 4.0, 0.5, False)  # fmt: skip
    expected = np.full(4 * rays + 3, np.nan)
    m = _foraging_shifted(0, expected, dist[None], layer[None], hit[None], colour,
                          values, 20.0, False)  # fmt: skip
    assert m == 4 * rays
    assert np.array_equal(got[:m], expected[:m])
    assert got[m:].tolist() == [1.0, 0.75 - 0.5, 0.75 + 0.5]


def test_circular_arena_placement_and_collisions():
    run = testing.build_run(small(**{"robot.count": 40, "world.items.count": 30}))
    w = run.world
    centre = np.array([150.0, 150.0])
    rng = np.random.default_rng(0)
    for _ in range(300):
        w.sense()
        w.command_speed[:] = rng.uniform(-4, 4, w.n)
        w.command_turn[:] = rng.uniform(-0.5, 0.5, w.n)
        w.move()
        d = np.linalg.norm(w.pos - centre, axis=1)
        assert (d + w.radius <= 140.0 + 1e-6).all(), "a robot crossed the wall"
        gaps = np.linalg.norm(w.pos[:, None] - w.pos[None], axis=-1)
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= 2 * w.radius - 1e-9
    items = np.linalg.norm(w.item_pos - centre, axis=1)
    assert (items + 12 <= 140 + 1e-6).all()


def test_report_includes_the_task_measures(tmp_path):
    data = small(**{"robot.count": 12, "scenario.steps": 1600})
    data["sweep"] = {"evolution.selection.type": ["best", "random"]}
    run_experiment(load_scenario(data), out=tmp_path, replicates=2)
    text, out = write_report(tmp_path, budget=0.5, plots=False)
    assert "colour_entropy" in text and "reward_per_robot" in text
    header = (out / "measures.csv").read_text().splitlines()[0]
    assert "colour_0_proportion" in header and "efficiency" in header
    run = swarmkit.load(tmp_path / "type=best" / "rep-000.h5")
    assert len(run.samples()["step"]) == 2  # one sample per 800-step generation


class StubRun:
    """Just enough of a RunData for the task's measures."""

    def __init__(self, per_colour, reward=0.5):
        n = 5
        self.scenario = {"task": {"final_fraction": 0.2}}
        self._s = {"step": np.arange(n) * 800.0}
        for k, c in enumerate(per_colour):
            self._s[f"collected_colour_{k}"] = np.full(n, c / n)
        self._s["reward_per_robot"] = np.full(n, reward)
        self._s["possible_ratio"] = np.full(n, 0.1)
        self._s["efficiency"] = np.full(n, 0.01)

    def samples(self):
        return self._s


def test_colour_entropy_and_similarity_by_hand():
    from swarmkit_plugins.foraging import CollaborativeCollection as task

    uniform = task.run_measures(StubRun([10] * 8))
    assert uniform["colour_entropy"] == pytest.approx(3.0)  # eq. 6.1 maximum
    assert uniform["reward_per_robot"] == 0.5
    one = task.run_measures(StubRun([0, 0, 0, 40, 0, 0, 0, 0]))
    assert one["colour_entropy"] == 0 and one["colour_3_proportion"] == 1
    # eq. 6.2: sorted before the dot product, so a permutation is identical
    same = task.condition_measures(
        [StubRun([1, 2, 3, 4, 0, 0, 0, 0]), StubRun([0, 4, 0, 3, 0, 2, 0, 1])]
    )
    assert same["colour_similarity_median"] == pytest.approx(1.0)
    a, b = np.array([1.0] * 8), np.array([0, 0, 0, 0, 0, 0, 0, 1.0])
    expected = (np.sort(a / np.linalg.norm(a)) @ np.sort(b)).item()
    differ = task.condition_measures([StubRun(a * 10), StubRun(b * 10)])
    assert differ["colour_similarity_median"] == pytest.approx(expected)


def test_colour_rewards_pay_per_colour_and_can_be_scheduled(tmp_path):
    data = testing.small_scenario(
        world__items__colours=2,
        task__colour_rewards=[1.0, -1.0],
        scenario__steps=800,
        scenario__sample_every=10,
    )
    data["world"]["items"]["count"] = 30
    data["schedule"] = [
        {"at": [400], "set": {"task.colour_rewards": [-1.0, 1.0]}},
    ]
    run = testing.run_small(data, tmp_path / "run.h5")
    s = run.samples()
    before, after = s["step"] <= 400, s["step"] > 400
    c0, c1 = s["collected_colour_0"], s["collected_colour_1"]
    np.testing.assert_allclose(s["reward"][before], (c0 - c1)[before])
    np.testing.assert_allclose(s["reward"][after], (c1 - c0)[after])
    assert (c0 + c1).sum() == s["items_collected"].sum() > 0
    assert run.schedule() == [(400, "task.colour_rewards", [-1.0, 1.0])]
    from swarmkit_plugins.foraging import ItemCollection

    m = ItemCollection.run_measures(run)
    assert set(m) >= {"reward_p1", "reward_p2", "early_reward_p2"}
    assert m["reward_p2"] == pytest.approx(s["reward"][after].mean())


def test_colour_rewards_must_match_the_colours(tmp_path):
    data = testing.small_scenario(task__colour_rewards=[1.0, 0.0, 2.0])
    with pytest.raises(swarmkit.RunFailed, match="3 values but the world has 1"):
        swarmkit.run(data, out=tmp_path)


def _rule_in_numpy(on_item, active, led, colour, min_robots, n_items):
    """The collaborative rule as first written (NumPy over the contacts):
    (rewards, collected, possible) or None below `min_robots` contacts."""
    robots = np.flatnonzero((on_item >= 0) & active)
    items = on_item[robots]
    if len(items) < min_robots:
        return None
    present = np.bincount(items, minlength=n_items)
    match = led[robots] == colour[items]
    n = np.bincount(items[match], minlength=n_items)
    collected = np.flatnonzero(n >= min_robots)
    rewards = np.zeros(len(on_item))
    winners = match & (n[items] >= min_robots)
    rewards[robots[winners]] = 1.0 / n[items[winners]]
    return rewards, collected, int(np.count_nonzero(present >= 2))


@settings(max_examples=120, deadline=None)
@given(st.integers(1, 12), st.integers(1, 6), st.integers(1, 4), st.data())
def test_the_compiled_rule_is_the_numpy_rule(n_robots, n_items, min_robots, data):
    from swarmkit_plugins.foraging import _collaborative

    def ints(lo, hi, size):
        return np.array(data.draw(st.lists(st.integers(lo, hi), min_size=size,
                                           max_size=size)))  # fmt: skip

    on_item, led, colour = (
        ints(-1, n_items - 1, n_robots),
        ints(0, 2, n_robots),
        ints(0, 2, n_items),
    )
    active = ints(0, 1, n_robots).astype(bool)
    present, matching = np.zeros(n_items, np.int64), np.zeros(n_items, np.int64)
    taken, rewards = np.zeros(n_items, np.int64), np.zeros(n_robots)
    contacts, possible, m, winners = _collaborative(
        on_item, active, led, colour, min_robots, present, matching, taken, rewards
    )
    want = _rule_in_numpy(on_item, active, led, colour, min_robots, n_items)
    assert contacts == np.count_nonzero((on_item >= 0) & active)
    assert not present.any() and not matching.any()  # scratch left clean
    if want is None:
        assert contacts < min_robots and not rewards.any()
        return
    assert np.array_equal(rewards, want[0])
    assert taken[:m].tolist() == want[1].tolist()
    assert possible == want[2] and winners == np.count_nonzero(want[0])
