"""Individual item collection (thesis §5.3, notes §1.5).

A robot whose centre lies strictly inside an item's footprint takes it:
+1 reward, the item vanishes and respawns at a random free position (after
the world's `items.respawn_delay`). If several robots are on one item in the
same step, the lowest robot index takes it (Roborobo updates robots in
index order). Only active robots (evaluating, in two-phase mEDEA) collect.
With `colour_rewards` an item of colour k is worth `colour_rewards[k]`
instead of 1 (negative: a poison item); a `[[schedule]]` may swap the
values to build a cyclic environment (beyond the thesis, §8.4).
"""

from __future__ import annotations

import attrs
import numba
import numpy as np

from swarmkit import Kernel, Task, at_least, between, geometry, hookimpl, param


@attrs.frozen
class ItemCollectionParams:
    """Parameters of `item-collection`."""

    colour_rewards: tuple[float, ...] = param(
        (),
        help="reward of an item of each colour (empty: every item is worth 1); "
        "one value per world.items.colours",
    )


class ItemCollection(Task):
    """Fitness = items collected; one item per robot per footprint contact."""

    robot_rows = frozenset()  # its per-robot arrays are scratch (transient)

    name = "item-collection"
    measure_meanings = {
        "items_collected": ("items collected since the previous sample", "items"),
    }
    Params = ItemCollectionParams
    live_params = frozenset({"colour_rewards"})
    #: per-step scratch of `_take_items` (all False / overwritten between
    #: steps), the rewards of a step without collections, the step kernel
    transient = frozenset(
        {"_taken", "_takers", "_taken_items", "_no_rewards", "_kernel"}
    )

    def setup(self, world) -> None:
        if len(world.item_pos) == 0:
            raise ValueError("item-collection needs items: set world.items.count > 0")
        values = self.params.colour_rewards
        if values and len(values) != world.item_colours:
            raise ValueError(
                f"task.colour_rewards has {len(values)} values but the world has "
                f"{world.item_colours} item colours (world.items.colours)"
            )
        self._colour = world.item_colour
        self._colour_counts = np.zeros(world.item_colours, np.int64)
        # in arrays, so the step kernel counts in place: items collected in
        # the run and since the last sample; reward since the last sample
        self._counts = np.zeros(2, np.int64)
        self._reward_since = np.zeros(1)
        self.reconfigure(self.params)
        # a step without collections returns this (read-only): no state to
        # clear afterwards, so quiet steps can be fused (`step_kernel`)
        self._no_rewards = np.zeros(world.n)
        self._no_rewards.flags.writeable = False
        self._taken = np.zeros(len(world.item_pos), np.bool_)
        self._takers = np.zeros(world.n, np.int64)
        self._taken_items = np.zeros(world.n, np.int64)

    @property
    def total(self) -> int:
        """Items collected in the run so far."""
        return int(self._counts[0])

    def step(self, world, active: np.ndarray) -> np.ndarray:
        # one call: contacts of active robots, the lowest index on each item
        m = _take_items(world.on_item, active, self._taken, self._takers,
                        self._taken_items)  # fmt: skip
        if not m:
            return self._no_rewards
        items = self._taken_items[:m].copy()  # ascending
        takers = self._takers[:m]
        rewards = np.zeros(world.n)
        if self._values is None:
            rewards[takers] = 1.0
        else:
            colours = self._colour[items]
            rewards[takers] = self._values[colours]
            self._colour_counts += np.bincount(
                colours, minlength=len(self._colour_counts)
            )
            self._reward_since[0] += float(self._values[colours].sum())
        world.remove_items(items)
        self._counts += len(items)
        return rewards

    def step_kernel(self, world) -> Kernel | None:
        """`step` in compiled code (`_collect_step`), for a world that
        removes items in compiled code (`World.removal_kernel`)."""
        values = np.zeros(0) if self._values is None else self._values
        return _removal_kernel(self, world, _collect_step, lambda: (
            world.on_item, self._taken, self._takers, self._taken_items, values,
            self._colour, self._colour_counts, self._counts, self._reward_since,
        ))  # fmt: skip

    def reconfigure(self, params) -> None:
        values = params.colour_rewards
        if values and len(values) != len(self._colour_counts):
            raise ValueError(
                f"colour_rewards needs {len(self._colour_counts)} values "
                f"(one per item colour); got {list(values)}"
            )
        self.params = params
        self._values = np.array(values, float) if values else None

    def restore_state(self, state) -> None:
        """Also reads a checkpoint written before the counters were arrays."""
        state = dict(state)
        if "total" in state:
            self._counts[:] = (state.pop("total"), state.pop("_since_sample"))
            self._reward_since[0] = state.pop("_reward_since")
        for gone in ("_rewards", "_rewarded"):  # a step leaves nothing to clear
            state.pop(gone, None)
        super().restore_state(state)

    def sample(self) -> dict[str, float]:
        out = {"items_collected": float(self._counts[1])}
        self._counts[1] = 0
        if self._values is not None:
            out["reward"] = float(self._reward_since[0])
            for k, n in enumerate(self._colour_counts.tolist()):
                out[f"collected_colour_{k}"] = float(n)
            self._colour_counts[:] = 0
            self._reward_since[0] = 0.0
        return out

    @classmethod
    def run_measures(cls, run) -> dict[str, float]:
        """With scheduled changes: per period between changes, the mean
        reward per sample over the period and over its first quarter
        (re-adaptation), and their means over the periods whose setting
        was seen before (returning periods)."""
        s = run.samples()
        changes = sorted({step for step, _, _ in run.schedule()})
        if "reward" not in s or not changes:
            return {}
        return schedule_period_measures(s["step"], s["reward"], changes)

    def summary(self) -> dict[str, float]:
        return {"items collected": float(self.total)}


def _removal_kernel(task: Task, world, function, own_args) -> Kernel | None:
    """A collection task's step kernel, ``function(active, rewards,
    *own_args(), *removal)`` with the world's removal kernel's args, for a
    world that removes items in compiled code (`World.removal_kernel`);
    kept on the task as `_kernel` until its params change (the engine
    compares kernels by identity first)."""
    cached = getattr(task, "_kernel", None)
    if cached is not None and cached[0] is task.params:
        return cached[1]
    removal = world.removal_kernel()
    if removal is None or removal.function is not geometry.remove_items:
        return None
    kernel = Kernel(function=function, args=(*own_args(), *removal.args))
    task._kernel = (task.params, kernel)
    return kernel


@numba.njit(cache=True)
def _collect_step(active, rewards, on_item, taken, takers, items, values, colour,
                  colour_counts, counts, reward_since, *removal):  # fmt: skip
    """`ItemCollection.step` with `rewards` written in place and the items
    removed by `geometry.remove_items(items, m, *removal)`; False, nothing
    changed, when the removal cannot run here or when eight or more items
    of valued colours are taken (NumPy sums those pairwise: Python keeps
    the order of additions)."""
    m = _take_items(on_item, active, taken, takers, items)
    if m >= 8 and values.shape[0]:
        return False
    if m and not geometry.remove_items(items, m, *removal):
        return False
    rewards[:] = 0.0
    if m == 0:
        return True
    if values.shape[0] == 0:
        for k in range(m):
            rewards[takers[k]] = 1.0
    else:
        total = 0.0
        for k in range(m):
            c = colour[items[k]]
            rewards[takers[k]] = values[c]
            colour_counts[c] += 1
            total += values[c]
        reward_since[0] += total
    counts[0] += m
    counts[1] += m
    return True


@numba.njit(cache=True)
def _collaborative(on_item, active, led, colour, min_robots, present, matching,
                   taken, rewards):  # fmt: skip
    """One step of the collaborative rule over the active robots' footprint
    contacts. Returns (contacts, possible, m, winners): with fewer contacts
    than `min_robots` nothing else is computed or written; else `possible`
    items have two or more robots on them, the m items with at least
    `min_robots` robots of their colour are collected (`taken[:m]`,
    ascending), and each of those `winners` robots gets `rewards[i]` =
    1 / (robots of the colour on its item). `present` and `matching` are
    scratch (per item, zero between calls).
    """
    contacts = 0
    for i in range(on_item.shape[0]):
        if on_item[i] >= 0 and active[i]:
            contacts += 1
    if contacts < min_robots:
        return contacts, 0, 0, 0
    for i in range(on_item.shape[0]):
        j = on_item[i]
        if j >= 0 and active[i]:
            present[j] += 1
            if led[i] == colour[j]:
                matching[j] += 1
    possible = 0
    m = 0
    for j in range(present.shape[0]):
        if present[j] >= 2:
            possible += 1
        if matching[j] >= min_robots:
            taken[m] = j
            m += 1
    winners = 0
    if m:
        for i in range(on_item.shape[0]):
            j = on_item[i]
            if (
                j >= 0
                and active[i]
                and led[i] == colour[j]
                and matching[j] >= min_robots
            ):
                rewards[i] = 1.0 / matching[j]
                winners += 1
    present[:] = 0
    matching[:] = 0
    return contacts, possible, m, winners


#: what `CollaborativeCollection._counts` holds, in order
_COUNTS = ("total", "collected", "steps", "rewarded_robots")


@numba.njit(cache=True)
def _tally(contacts, possible, m, winners, min_robots, taken, colour, n_items,
           counts, sums, by_colour):  # fmt: skip
    """Counts one step of `_collaborative` (its four results) into the
    collaborative task's counters (`_COUNTS`, the sums of the possible
    ratio and of the efficiency, the items per colour), in the order the
    sample's means are summed."""
    counts[2] += 1
    if contacts < min_robots:
        return
    sums[0] += possible / n_items
    if m:
        for k in range(m):
            by_colour[colour[taken[k]]] += 1
        counts[3] += winners
        counts[1] += m
        counts[0] += m
        sums[1] += m / max(possible, 1)


@numba.njit(cache=True)
def _collaborative_step(active, rewards, on_item, led, colour, min_robots, present,
                        matching, taken, n_items, counts, sums, by_colour,
                        *removal):  # fmt: skip
    """`CollaborativeCollection.step` with `rewards` written in place and
    the items removed by `geometry.remove_items(taken, m, *removal)`;
    False, with the counters unchanged, when the removal cannot run here
    (the engine then calls `step`, which does the step again)."""
    rewards[:] = 0.0
    contacts, possible, m, winners = _collaborative(
        on_item, active, led, colour, min_robots, present, matching, taken, rewards
    )
    if m and not geometry.remove_items(taken, m, *removal):
        return False
    _tally(contacts, possible, m, winners, min_robots, taken, colour, n_items,
           counts, sums, by_colour)  # fmt: skip
    return True


@numba.njit(cache=True)
def _take_items(on_item, active, taken, takers, items):
    """Which active robots take which items this step: for every item under
    an active robot's centre, the lowest such robot index. Writes the m
    (item, robot) pairs in ascending item order into `items[:m]` and
    `takers[:m]` and returns m; `taken` (per item) is all False again after.
    """
    m = 0
    for i in range(on_item.shape[0]):
        j = on_item[i]
        if j >= 0 and active[i] and not taken[j]:
            taken[j] = True
            items[m] = j
            takers[m] = i
            m += 1
    if m > 1:
        order = np.argsort(items[:m])
        items[:m] = items[:m][order]
        takers[:m] = takers[:m][order]
    for k in range(m):
        taken[items[k]] = False
    return m


@attrs.frozen
class CollaborativeParams:
    """Parameters of `collaborative-collection`."""

    min_robots: int = param(
        2,
        help="robots with the item's colour needed to collect it",
        validator=at_least(1),
    )
    final_fraction: float = param(
        0.2,
        help="window for the per-run measures: the last fraction of the "
        "samples (thesis: the final 20 %)",
        validator=between(0, 1),
    )


class CollaborativeCollection(Task):
    """Ch. 6 collection: >= 2 robots on the footprint showing the item's colour.

    The matching robots share 1 point (1/n each); robots of another colour
    neither block nor share (notes §2.4). Logged every sample: items
    collected, `possible_ratio` (items with >= 2 robots on them, any colour,
    per item and step), `efficiency` (collected / possible per step, 0 when
    none is possible), `reward_per_robot` (mean reward of a rewarded robot:
    0.5 for pairs) and `collected_colour_k` per colour.
    """

    robot_rows = frozenset({"_rewards"})

    name = "collaborative-collection"
    measure_meanings = {
        "items_collected": ("items collected since the previous sample", "items"),
        "possible_ratio": (
            "mean share of items with two or more robots on them, per step",
            "",
        ),
        "efficiency": (
            "mean of collected items / items where collection was possible, per step",
            "",
        ),
        "reward_per_robot": ("mean reward of a rewarded robot in the window", ""),
        **{
            f"collected_colour_{k}": (
                f"items of colour {k} collected in the window",
                "items",
            )
            for k in range(64)
        },  # fmt: skip
    }
    Params = CollaborativeParams
    #: `_collaborative`'s scratch and the step kernel
    transient = frozenset({"_present", "_matching", "_taken", "_kernel"})

    def setup(self, world) -> None:
        if len(world.item_pos) == 0:
            raise ValueError("collaborative-collection needs world.items.count > 0")
        if "led" not in world.robot_state:
            raise ValueError("collaborative-collection needs an led-colour actuator")
        self.n_items = len(world.item_pos)
        self.colours = world.item_colours
        self._rewards = np.zeros(world.n)
        # in arrays, so the step kernel counts in place (`_tally`): items
        # collected in the run; since the last sample the items collected,
        # the steps and the robots rewarded, and the sums of the possible
        # ratio and the efficiency; items collected per colour
        self._counts = np.zeros(len(_COUNTS), np.int64)
        self._sums = np.zeros(2)
        self._by_colour = np.zeros(self.colours, np.int64)
        # `_collaborative`'s scratch: robots per item, matching robots per
        # item, the items collected
        self._present = np.zeros(self.n_items, np.int64)
        self._matching = np.zeros(self.n_items, np.int64)
        self._taken = np.zeros(self.n_items, np.int64)

    @property
    def total(self) -> int:
        """Items collected in the run so far."""
        return int(self._counts[_COUNTS.index("total")])

    def _reset_window(self) -> None:
        self._counts[1:] = 0
        self._sums[:] = 0.0
        self._by_colour[:] = 0

    def step(self, world, active: np.ndarray) -> np.ndarray:
        self._rewards[:] = 0.0
        led = world.robot_state["led"]
        # fmt: off
        contacts, possible, m, winners = _collaborative(
            world.on_item, active, led, world.item_colour, self.params.min_robots,
            self._present, self._matching, self._taken, self._rewards,
        )
        _tally(contacts, possible, m, winners, self.params.min_robots, self._taken,
               world.item_colour, self.n_items, self._counts, self._sums,
               self._by_colour)
        # fmt: on
        if m:
            world.remove_items(self._taken[:m].copy())
        return self._rewards

    def step_kernel(self, world) -> Kernel | None:
        """`step` in compiled code (`_collaborative_step`), for a world that
        removes items in compiled code (`World.removal_kernel`)."""
        return _removal_kernel(self, world, _collaborative_step, lambda: (
            world.on_item, world.robot_state["led"], world.item_colour,
            self.params.min_robots, self._present, self._matching, self._taken,
            self.n_items, self._counts, self._sums, self._by_colour,
        ))  # fmt: skip

    def restore_state(self, state) -> None:
        """Also reads a checkpoint written before the counters were arrays."""
        state = dict(state)
        if "total" in state:
            old = ("total", "_collected", "_steps", "_rewarded_robots")
            self._counts[:] = [state.pop(k) for k in old]
            self._sums[:] = (state.pop("_possible"), state.pop("_efficiency"))
        super().restore_state(state)

    def sample(self) -> dict[str, float]:
        _, collected, steps, rewarded = (int(c) for c in self._counts)
        steps = max(steps, 1)
        out = {
            "items_collected": float(collected),
            "possible_ratio": float(self._sums[0]) / steps,
            "efficiency": float(self._sums[1]) / steps,
            "reward_per_robot": collected / rewarded if rewarded else float("nan"),
        }
        out.update(
            {f"collected_colour_{k}": float(c) for k, c in enumerate(self._by_colour)}
        )
        self._reset_window()
        return out

    def summary(self) -> dict[str, float]:
        return {"items collected": float(self.total)}

    @classmethod
    def run_measures(cls, run) -> dict[str, float]:
        """Colour proportions and their entropy (eq. 6.1), reward per item,
        possible ratio and efficiency over the final window."""
        s = run.samples()
        frac = run.scenario["task"].get("final_fraction", 0.2)
        start = int(np.floor((1 - frac) * len(s["step"])))
        counts = np.array(
            [
                s[k].sum()
                for k in sorted(
                    (k for k in s if k.startswith("collected_colour_")),
                    key=lambda k: int(k.rsplit("_", 1)[1]),
                )
            ]
        )
        p = counts / counts.sum() if counts.sum() else np.zeros_like(counts, float)
        nz = p[p > 0]
        out = {f"colour_{k}_proportion": float(v) for k, v in enumerate(p)}
        out["colour_entropy"] = float(-(nz * np.log2(nz)).sum())
        rewards = s["reward_per_robot"][start:]
        out["reward_per_robot"] = (
            float(np.nanmean(rewards)) if np.isfinite(rewards).any() else float("nan")
        )
        out["possible_ratio"] = float(s["possible_ratio"][start:].mean())
        out["efficiency"] = float(s["efficiency"][start:].mean())
        return out

    @classmethod
    def report_figures(cls, experiment, measures, out) -> list:
        """Thesis Fig. 6.3-6.5 analogues (see `_collaborative_figures`)."""
        return _collaborative_figures(experiment, measures, out)

    @classmethod
    def condition_measures(cls, runs) -> dict[str, float]:
        """Mean sorted-normalised dot-product similarity of colour proportions
        between pairs of runs (eq. 6.2)."""
        vectors = []
        for run in runs:
            m = cls.run_measures(run)
            v = np.array(
                sorted(
                    val
                    for key, val in m.items()
                    if key.startswith("colour_") and key.endswith("_proportion")
                )
            )
            norm = np.linalg.norm(v)
            if norm > 0:
                vectors.append(v / norm)
        if len(vectors) < 2:
            return {}
        sims = [float(a @ b) for i, a in enumerate(vectors) for b in vectors[i + 1 :]]
        q1, med, q3 = np.percentile(sims, [25, 50, 75])
        return {
            "colour_similarity_median": float(med),
            "colour_similarity_q1": float(q1),
            "colour_similarity_q3": float(q3),
        }


def schedule_period_measures(steps, values, changes) -> dict[str, float]:
    """Per-period means of a sampled measure between scheduled changes.

    Period k runs from one change to the next. Periods from the third on
    count as *returning*: in a two-state cycle their setting was already
    trained two periods earlier.
    """
    bounds = [0, *changes, int(steps[-1]) + 1]
    out: dict[str, float] = {}
    early, whole = [], []
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=False), start=1):
        inside = (steps > a) & (steps <= b)
        v = values[inside]
        if not len(v):
            continue
        first = v[: max(1, len(v) // 4)]
        out[f"reward_p{k}"] = float(v.mean())
        out[f"early_reward_p{k}"] = float(first.mean())
        if k >= 3:
            early.append(float(first.mean()))
            whole.append(float(v.mean()))
    if early:
        out["returning_early_reward"] = float(np.mean(early))
        out["returning_reward"] = float(np.mean(whole))
    return out


@hookimpl
def swarmkit_register_components():
    return [ItemCollection, CollaborativeCollection]


def _collaborative_figures(exp, measures, out):
    """Thesis Fig. 6.3-6.5 analogues: per-generation ratios, colours, entropy."""
    import matplotlib.pyplot as plt

    from swarmkit.plots import save_figure

    conditions = [c for c in exp.conditions if exp.runs[c]]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for ax, key, title in (
        (axes[0, 0], "possible_ratio", "items with >= 2 robots on them (per item)"),
        (axes[0, 1], "efficiency", "collected / possible"),
    ):
        for c in conditions:
            series = np.stack([r.samples()[key] for r in exp.runs[c]])
            q1, med, q3 = np.nanpercentile(series, [25, 50, 75], axis=0)
            x = np.arange(len(med))
            ax.plot(x, med, label=c)
            ax.fill_between(x, q1, q3, alpha=0.25, lw=0)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("sample (generation)")
        ax.legend(fontsize=7, frameon=False)
        ax.grid(alpha=0.3)
    ax = axes[1, 0]
    colours = sorted(k for k in measures[conditions[0]] if k.endswith("_proportion"))
    width = 0.8 / len(conditions)
    for i, c in enumerate(conditions):
        data = [measures[c][k] for k in colours]
        pos = np.arange(len(colours)) + i * width
        ax.boxplot(data, positions=pos, widths=width * 0.9, manage_ticks=False)
        ax.plot([], [], label=c)
    ax.set_xticks(
        np.arange(len(colours)) + 0.4 - width / 2, [k.split("_")[1] for k in colours]
    )
    ax.set_title(
        "proportion collected per colour (boxes left to right: "
        + ", ".join(conditions)
        + ")",
        fontsize=9,
    )
    ax.axhline(1 / len(colours), color="grey", ls="--", lw=1)
    ax.grid(alpha=0.3, axis="y")
    ax = axes[1, 1]
    ax.boxplot([measures[c]["colour_entropy"] for c in conditions], manage_ticks=False)
    ax.set_xticks(np.arange(1, len(conditions) + 1), conditions, fontsize=8)
    ax.axhline(np.log2(len(colours)), color="grey", ls="--", lw=1)
    ax.set_title("entropy of the colour proportions (eq. 6.1)", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    files = save_figure(fig, out, "colours")
    return files + _typical_run_figure(exp, measures, conditions[0], out)


def _typical_run_figure(exp, measures, condition, out):
    """Fig. 6.6 analogue: items of each colour per generation, stacked, for
    the run with the median f_c of `condition`."""
    import matplotlib.pyplot as plt

    from swarmkit.plots import save_figure

    runs = exp.runs[condition]
    f_c = measures[condition]["f_c"]
    run = runs[int(np.argsort(f_c)[len(f_c) // 2])]
    s = run.samples()
    keys = sorted(
        (k for k in s if k.startswith("collected_colour_")),
        key=lambda k: int(k.rsplit("_", 1)[1]),
    )
    fig, ax = plt.subplots(figsize=(7, 4))
    colours = plt.cm.RdYlGn(np.linspace(0, 1, len(keys)))  # red -> green, as the LEDs
    ax.stackplot(
        np.arange(len(s["step"])),
        [s[k] for k in keys],
        colors=colours,
        labels=[k.rsplit("_", 1)[1] for k in keys],
    )
    ax.set_xlabel("sample (generation)")
    ax.set_ylabel("items collected")
    ax.set_title(
        f"items per colour, {condition}, {run.path.name} (median f_c)", fontsize=9
    )
    ax.legend(title="colour", fontsize=7, ncol=2, frameon=False, loc="upper left")
    return save_figure(fig, out, "colours_typical_run")
