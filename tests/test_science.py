"""Small seeded science checks (thesis ch. 5): strong task-driven selection
beats random selection on item collection; and a weak pressure beats it
when robots store genomes while evaluating too (the lists are long enough
for the tournament to compare two or more).

Reduced scale, to stay short in CI: the quickstart arena (20 robots, 40
items, 400 x 400 px), T_e = 500 - U{0..125}, T_l = 100, 15,000 steps (about
25 generations), 5 or 6 seeds per condition. The full-scale experiments are
scenarios/selection-pressure.toml and
selection-pressure-listen-and-evaluate.toml (docs/reproduction-ch5.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

import swarmkit

QUICKSTART = Path(__file__).resolve().parent.parent / "scenarios" / "quickstart.toml"


def final_fitness(theta: float, seed: int, out, **overrides) -> float:
    return float(final_run(theta, seed, out, **overrides).swarm_fitness[-5:].mean())


def final_run(theta: float, seed: int, out, **overrides):
    """A 15,000-step quickstart run; its swarm fitness has >= 20 generations."""
    path = swarmkit.run(
        QUICKSTART,
        seed=seed,
        steps=15_000,
        out=out,
        overrides={"evolution.selection.pressure": theta, **overrides},
    )
    run = swarmkit.load(path)
    assert len(run.swarm_fitness) >= 20
    return run


def test_strong_selection_beats_random_selection(tmp_path):
    best = [final_fitness(1.0, s, tmp_path / f"best{s}") for s in range(5)]
    rand = [final_fitness(0.0, s, tmp_path / f"rand{s}") for s in range(5)]
    p = mannwhitneyu(best, rand, alternative="greater").pvalue
    assert p < 0.05, (best, rand)
    assert np.median(best) > 1.5 * np.median(rand), (best, rand)


def test_storing_while_evaluating_makes_a_weak_pressure_beat_random(tmp_path):
    # 40 robots in the quickstart arena, genomes stored in both phases
    change = {"evolution.store_during": "always", "robot.count": 40}
    weak = [final_run(0.25, s, tmp_path / f"w{s}", **change) for s in range(6)]
    rand = [final_run(0.0, s, tmp_path / f"r{s}", **change) for s in range(6)]
    # the mechanism: the lists are long, so theta = 0.25 compares >= 2 entries
    share = np.mean([r.samples()["selection_two_or_more"][-10:].mean() for r in weak])
    assert share > 0.8, share
    f_weak = [float(r.swarm_fitness[-8:].mean()) for r in weak]
    f_rand = [float(r.swarm_fitness[-8:].mean()) for r in rand]
    assert mannwhitneyu(f_weak, f_rand, alternative="greater").pvalue < 0.05
    assert np.median(f_weak) > 1.3 * np.median(f_rand), (f_weak, f_rand)
