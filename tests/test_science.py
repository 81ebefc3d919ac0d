"""A small seeded science check (thesis ch. 5): strong task-driven selection
beats random selection on item collection.

Reduced scale, to stay short in CI: the quickstart arena (20 robots, 40
items, 400 x 400 px), T_e = 500 - U{0..125}, T_l = 100, 15,000 steps (about
25 generations), 5 seeds per condition. The full-scale experiment is
scenarios/selection-pressure.toml.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

import swarmkit

QUICKSTART = Path(__file__).resolve().parent.parent / "scenarios" / "quickstart.toml"


def final_fitness(theta: float, seed: int, out) -> float:
    path = swarmkit.run(
        QUICKSTART,
        seed=seed,
        steps=15_000,
        out=out,
        overrides={"evolution.selection.pressure": theta},
    )
    sf = swarmkit.load(path).swarm_fitness
    assert len(sf) >= 20
    return float(sf[-5:].mean())  # mean swarm fitness of the last 5 generations


def test_strong_selection_beats_random_selection(tmp_path):
    best = [final_fitness(1.0, s, tmp_path / f"best{s}") for s in range(5)]
    rand = [final_fitness(0.0, s, tmp_path / f"rand{s}") for s in range(5)]
    p = mannwhitneyu(best, rand, alternative="greater").pvalue
    assert p < 0.05, (best, rand)
    assert np.median(best) > 1.5 * np.median(rand), (best, rand)
