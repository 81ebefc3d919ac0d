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


def plot_experiment(exp, per_condition, target, budget, out: Path) -> list[Path]:
    """Write both figures as PNG and PDF into `out`; return the files."""
    return [
        *save_figure(_fitness_figure(exp, target, budget), out, "swarm_fitness"),
        *save_figure(_measures_figure(per_condition), out, "measures"),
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
        ax.set_title(f"{key}\n{meaning}" if meaning else key, fontsize=8)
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
    ax.set_title(exp.scenario.get("scenario", {}).get("name", ""))
    ax.legend(fontsize=7, frameon=False)
    ax.grid(alpha=0.3)
    return fig


def _measures_figure(per_condition):
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5))
    conditions = list(per_condition)
    rng = np.random.default_rng(0)  # jitter of the points only
    for ax, k in zip(axes.flat, metrics.MEASURES, strict=True):
        data = [per_condition[c][k] for c in conditions]
        pos = np.arange(1, len(conditions) + 1)
        if all(np.ptp(d) > 0 for d in data if len(d) > 1):
            parts = ax.violinplot(data, pos, showmedians=True, widths=0.8)
            for body in parts["bodies"]:
                body.set_alpha(0.35)
        else:  # a violin needs spread: show medians only
            ax.scatter(pos, [np.median(d) for d in data], marker="_", s=400, c="k")
        for p, d in zip(pos, data, strict=True):
            ax.scatter(p + rng.uniform(-0.12, 0.12, len(d)), d, s=8, c="k", alpha=0.6)
        ax.set_xticks(pos, conditions, rotation=30, ha="right", fontsize=7)
        ax.set_title(LABELS[k], fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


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
