"""Figures of an experiment (needs the `plot` extra: matplotlib).

- `swarm_fitness.png/.pdf`: swarm fitness per generation, the median line
  and interquartile band of each condition (thesis Fig. 5.2), with the
  budget point and the target marked;
- `measures.png/.pdf`: one violin per condition for each online measure,
  with every run as a point (thesis Fig. 5.3);
- `samples.png/.pdf`: every sampled measure (the task's and the
  strategy's, e.g. odNEAT's species per robot and controller size, thesis
  Fig. 7.4-7.7) over the run, median and IQR per condition.
"""

from __future__ import annotations

import textwrap
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import metrics  # noqa: E402

LABELS = {
    "f_c": "f_c: average accumulated swarm fitness",
    "f_b": "f_b: fixed-budget swarm fitness",
    "g_f": "g_f: generations to reach the target",
    "f_a": "f_a: accumulated fitness above target",
}


UNITS = {
    "f_c": "swarm fitness",
    "f_b": "swarm fitness",
    "g_f": "generations",
    "f_a": "swarm fitness × generations",
}
#: below this many runs in a condition, box plots with every run instead of violins
MIN_VIOLIN_RUNS = 10


def plot_experiment(
    exp, per_condition, target, budget, out: Path, tests=()
) -> list[Path]:
    """Write the figures as PNG and PDF into `out`; return the files.

    :param tests: the report's comparison rows; significant ones are marked.
    """
    return [
        *save_figure(_fitness_figure(exp, target, budget), out, "swarm_fitness"),
        *save_figure(_measures_figure(per_condition, tests), out, "measures"),
        *save_figure(_samples_figure(exp), out, "samples"),
    ]


def _samples_figure(exp):
    """Every sampled measure over the run: median and IQR per condition, one
    panel per measure that has values, titled by its meaning."""
    runs = [r for c in exp.conditions for r in exp.runs[c]]
    length = min(len(r.samples()["step"]) for r in runs)
    steps = runs[0].samples()["step"][:length]
    keys = sorted(set.intersection(*(set(r.samples()) for r in runs)) - {"step"})
    keys = [  # a measure without a single value (e.g. no reward yet) is no panel
        k for k in keys
        if any(np.isfinite(r.samples()[k][:length]).any() for r in runs)
    ]  # fmt: skip
    meanings = runs[0].sample_meanings()
    cols = min(3, max(1, len(keys)))
    rows = max(1, -(-len(keys) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.6 * rows + 0.6),
                             squeeze=False)  # fmt: skip
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(exp.conditions)))
    for ax, key in zip(axes.flat, keys, strict=False):
        for colour, c in zip(colours, exp.conditions, strict=True):
            if not exp.runs[c]:
                continue
            series = np.stack([r.samples()[key][:length] for r in exp.runs[c]])
            with warnings.catch_warnings():  # samples with no value yet: gaps
                warnings.simplefilter("ignore", RuntimeWarning)
                q1, med, q3 = np.nanpercentile(series, [25, 50, 75], axis=0)
            ax.plot(steps, med, color=colour, lw=1.2, label=c)
            ax.fill_between(steps, q1, q3, color=colour, alpha=0.2, lw=0)
        meaning, unit = meanings.get(key, ("", ""))
        wrapped = textwrap.fill(meaning, 52)  # panels sit side by side
        ax.set_title(f"{key}\n{wrapped}" if meaning else key, fontsize=8)
        ax.set_ylabel(unit or "value", fontsize=8)
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(keys) :]:
        ax.remove()
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)),
               fontsize=7, frameon=False, title="median and interquartile range",
               title_fontsize=7)  # fmt: skip
    fig.tight_layout(rect=(0, 0.5 / fig.get_figheight(), 1, 1))
    return fig


def save_figure(fig, out: Path, name: str) -> list[Path]:
    """Save `fig` as out/name.png and out/name.pdf, close it, return the paths."""
    files = []
    for ext in ("png", "pdf"):
        path = Path(out) / f"{name}.{ext}"
        fig.savefig(path, dpi=150, bbox_inches="tight")
        files.append(path)
    plt.close(fig)
    return files


def _fitness_figure(exp, target, budget):
    fig, ax = plt.subplots(figsize=(7, 4.2))
    gens = np.arange(exp.generations)
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(exp.conditions)))
    for colour, c in zip(colours, exp.conditions, strict=True):
        f = exp.swarm_fitness(c)
        if len(f) == 0:
            continue
        q1, med, q3 = np.percentile(f, [25, 50, 75], axis=0)
        ax.plot(gens, med, color=colour, lw=1.5, label=f"{c} (n={len(f)})")
        ax.fill_between(gens, q1, q3, color=colour, alpha=0.25, lw=0)
    b = metrics.budget_index(exp.generations, budget)
    ax.axvline(b, color="grey", ls=":", lw=1, label=f"budget ({budget:g})")
    ax.axhline(target, color="grey", ls="--", lw=1, label="target")
    sampled = any(
        "swarm_fitness" in r.samples() for c in exp.conditions for r in exp.runs[c]
    )
    if sampled:  # the strategy's own series (odNEAT: eq. 7.4, one per sample)
        every = exp.scenario.get("scenario", {}).get("sample_every", "")
        ax.set_xlabel(f"sample (every {every} steps)")
        ax.set_ylabel("swarm fitness (mean over robots, eq. 7.4)")
    else:
        ax.set_xlabel("generation")
        ax.set_ylabel("swarm fitness (eq. 5.1)")
    _mark_schedule(ax, exp, sampled)
    meta = exp.scenario.get("scenario", {})
    ax.set_title(meta.get("description") or meta.get("name", ""), fontsize=9)
    ax.legend(fontsize=7, frameon=False, loc="upper center",
              bbox_to_anchor=(0.5, -0.16), ncol=3)  # fmt: skip
    ax.grid(alpha=0.3)
    return fig


def _mark_schedule(ax, exp, sampled: bool) -> None:
    """Vertical lines where `[[schedule]]` changes fired (first run's clock)."""
    runs = [r for c in exp.conditions for r in exp.runs[c]]
    if not runs or not runs[0].schedule():
        return
    run = runs[0]
    steps = sorted({step for step, _, _ in run.schedule()})
    if sampled:
        positions = np.searchsorted(run.samples()["step"], steps)
    else:  # the generation that was running when the change fired
        positions = np.searchsorted(run.swarm_fitness_steps(), steps)
    for i, x in enumerate(positions):
        ax.axvline(x, color="tab:red", lw=0.8, alpha=0.5,
                   label="schedule change" if i == 0 else None)  # fmt: skip


def _measures_figure(per_condition, tests=()):
    fig, axes = plt.subplots(2, 2, figsize=(9, 7))
    conditions = list(per_condition)
    rng = np.random.default_rng(0)  # jitter of the points only
    few = min(len(per_condition[c]["f_c"]) for c in conditions) < MIN_VIOLIN_RUNS
    for ax, k in zip(axes.flat, metrics.MEASURES, strict=True):
        data = [
            per_condition[c][k][np.isfinite(per_condition[c][k])] for c in conditions
        ]
        pos = np.arange(1, len(conditions) + 1)
        if few or not all(np.ptp(d) > 0 for d in data if len(d) > 1):
            ax.boxplot(data, positions=pos, widths=0.5, showfliers=False,
                       medianprops={"color": "tab:red"})  # fmt: skip
        else:
            parts = ax.violinplot(data, pos, showmedians=True, widths=0.8)
            for body in parts["bodies"]:
                body.set_alpha(0.35)
        for p, d in zip(pos, data, strict=True):
            ax.scatter(p + rng.uniform(-0.12, 0.12, len(d)), d, s=8, c="k", alpha=0.6)
        hidden = _mark_significant(ax, k, conditions, data, tests)
        ax.set_xticks(pos, conditions, rotation=30, ha="right", fontsize=7)
        more = f" (+{hidden} pairs: mann_whitney.csv)" if hidden else ""
        ax.set_title(LABELS[k] + more, fontsize=9)
        ax.set_ylabel(UNITS[k], fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    shape = "box plots" if few else "violins"
    fig.suptitle(
        f"one dot per run; {shape}; brackets: significant after correction "
        f"(adjusted p < {metrics.SIGNIFICANCE})", fontsize=8,
    )  # fmt: skip
    fig.tight_layout()
    return fig


def bracket_levels(spans: list[tuple[int, int]]) -> list[int]:
    """The level of each bracket (a, b), a < b: the lowest at which it meets
    no other; shorter brackets go lower, so nested pairs read inside-out."""
    levels = [0] * len(spans)
    taken: list[list[tuple[int, int]]] = []
    for i in sorted(range(len(spans)), key=lambda i: (spans[i][1] - spans[i][0], i)):
        a, b = spans[i]
        level = next(  # sharing an end is meeting
            k
            for k, used in enumerate([*taken, []])
            if all(b < lo or a > hi for lo, hi in used)
        )
        if level == len(taken):
            taken.append([])
        taken[level].append((a, b))
        levels[i] = level
    return levels


def _mark_significant(ax, measure, conditions, data, tests, limit: int = 10) -> int:
    """Brackets with stars over the pairs significant after correction, at
    most `limit` levels of them; returns how many did not fit."""
    pairs = [r for r in tests if r["measure"] == measure and r["significant"]]
    if not pairs:
        return 0
    values = np.concatenate([d for d in data if len(d)] or [np.zeros(1)])
    top, span = float(values.max()), float(np.ptp(values)) or 1.0
    index = {c: i + 1 for i, c in enumerate(conditions)}
    spans = [tuple(sorted((index[r["a"]], index[r["b"]]))) for r in pairs]
    levels = bracket_levels(spans)
    for r, (a, b), level in zip(pairs, spans, levels, strict=True):
        if level >= limit:
            continue
        y = top + span * (0.08 + 0.11 * level)
        ax.plot([a, a, b, b], [y - span * 0.02, y, y, y - span * 0.02], c="k", lw=0.8)
        stars = (
            "***"
            if r["p_adjusted"] < 0.001
            else "**"
            if r["p_adjusted"] < 0.01
            else "*"
        )
        ax.text((a + b) / 2, y, stars, ha="center", va="bottom", fontsize=8)
    highest = min(max(levels), limit - 1)
    bottom, _ = ax.get_ylim()
    ax.set_ylim(bottom, top + span * (0.08 + 0.11 * highest + 0.1))  # room for stars
    return sum(level >= limit for level in levels)


def plot_network(graph, path, title: str = "") -> None:
    """Draw a network genome (`Controller.genome_graph`) to an image file.

    Columns: bias and inputs on the left, outputs on the right, hidden
    neurons in between by their depth along feed-forward links. Edge colour
    is the sign of the weight, width its size; disabled links are dotted,
    recurrent ones curved.
    """
    import networkx as nx

    from .networks import layout

    kinds = nx.get_node_attributes(graph, "kind")
    pos = layout(graph)
    last = max((x for x, _ in pos.values()), default=1.0)
    columns: dict[float, list] = {}
    for n, (x, _) in pos.items():
        columns.setdefault(x, []).append(n)
    fig, ax = plt.subplots(
        figsize=(4.5 + 1.5 * last, 1 + 0.5 * max(map(len, columns.values())))
    )
    colours = {
        "bias": "#999999",
        "input": "#4c72b0",
        "output": "#dd8452",
        "hidden": "#55a868",
    }
    weights = [abs(d.get("weight", 1.0)) for _, _, d in graph.edges(data=True)]
    scale = max(weights, default=1.0) or 1.0
    for a, b, d in graph.edges(data=True):
        w = d.get("weight", 1.0)
        nx.draw_networkx_edges(
            graph, pos, edgelist=[(a, b)], ax=ax, width=0.5 + 2.5 * abs(w) / scale,
            edge_color="#c44e52" if w < 0 else "#4c72b0",
            style="solid" if d.get("enabled", True) else "dotted",
            connectionstyle="arc3,rad=0.35" if d.get("recurrent") else "arc3",
            arrows=True, arrowsize=8, node_size=300,
        )  # fmt: skip
    nx.draw_networkx_nodes(
        graph, pos, ax=ax, node_size=300,
        node_color=[colours.get(kinds[n], "#cccccc") for n in graph],
    )  # fmt: skip
    labels = nx.get_node_attributes(graph, "label")
    for n, (x, y) in pos.items():
        kind = kinds.get(n)
        if kind in ("bias", "input"):
            ax.text(x - 0.08, y, str(labels.get(n, n)), ha="right", va="center",
                    fontsize=6)  # fmt: skip
        elif kind == "output":
            ax.text(x + 0.08, y, str(labels.get(n, n)), ha="left", va="center",
                    fontsize=6)  # fmt: skip
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], marker="o", ls="", color=c, label=k) for k, c in colours.items()
    ] + [
        Line2D([], [], color="#4c72b0", label="positive weight"),
        Line2D([], [], color="#c44e52", label="negative weight"),
        Line2D([], [], color="0.4", ls=":", label="disabled"),
    ]
    ax.legend(handles=handles, fontsize=6, loc="upper center",
              bbox_to_anchor=(0.5, 0.0), ncol=4, frameon=False)  # fmt: skip
    ax.margins(x=0.35)
    ax.set_title(title + "\n(width: |weight|; curved: recurrent)", fontsize=9)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
