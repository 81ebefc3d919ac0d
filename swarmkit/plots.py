"""Figures of an experiment (needs the `plot` extra: matplotlib).

- `swarm_fitness.png/.pdf`: swarm fitness per generation, the median line
  and interquartile band of each condition (thesis Fig. 5.2), with the
  budget point and the target marked;
- `measures.png/.pdf`: one violin per condition for each online measure,
  with every run as a point (thesis Fig. 5.3).
"""

from __future__ import annotations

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
    ]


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
