"""Regression towards two random target networks (FAEA, thesis §8.3, notes §5.3).

Not an embodied task: the task drives the controller itself (one input x,
one output), so the scenario has no sensors and no actuators, and one step
is one generation. Each step every robot's network is evaluated on
`samples` fresh inputs x ~ U[-1, 1) (on the code's 1/5000 grid, or a fixed
grid with `sampling = "grid"`); error = mean |y_target(x) - y(x)| (the
code's Euclidean norm in one dimension) and reward = fitness = 2 - error
on the current target. The error on every target is logged, so forgetting
can be measured while the other task is trained.

Targets are grown like the code's `createRandomGenome`: the minimal
network plus `target_nodes` split nodes and `target_connections` links,
then `target_perturbations` rounds of N(0, target_sigma^2) on every weight.
`target` is changed during a run by a `[[schedule]]` (the task switch).
"""

from __future__ import annotations

from typing import Literal

import attrs
import numpy as np

from swarmkit import Task, at_least, between, hookimpl, param
from swarmkit_plugins.network import random_structure, relax


@attrs.frozen
class RegressionParams:
    """Parameters of `regression`."""

    target: int = param(
        1, help="the target network fitness is measured on (1 or 2)",
        validator=between(1, 2),
    )  # fmt: skip
    samples: int = param(200, help="inputs per evaluation", validator=at_least(1))
    sampling: Literal["random", "grid"] = param(
        "random",
        help="random: fresh inputs every generation (the code); grid: a fixed "
        "evenly spaced grid on [-1, 1] (noise-free)",
    )
    threshold: float = param(
        0.05,
        help="error counted as re-adapted (generations-to-threshold measure)",
        validator=at_least(0),
    )
    target_nodes: int = param(
        8, help="nodes added to each target", validator=at_least(0)
    )
    target_connections: int = param(
        16, help="connections added to each target", validator=at_least(0)
    )
    target_perturbations: int = param(
        80, help="rounds of Gaussian noise on the targets' weights",
        validator=at_least(0),
    )  # fmt: skip
    target_sigma: float = param(
        0.1, help="standard deviation of those rounds", validator=at_least(0)
    )
    target_recurrent_probability: float = param(
        0.2, help="probability that a target's added connection is recurrent",
        validator=between(0, 1),
    )  # fmt: skip
    target_seed: int = param(
        -1,
        help="seed of the two targets (-1: drawn from the run's seed, so every "
        "replicate has its own pair)",
    )
    relaxation: int = param(
        31, help="synchronous updates per input for the targets", validator=at_least(1)
    )


class Target:
    """One random target network, evaluated like the population's."""

    def __init__(self, rng, p: RegressionParams):
        self.structure, w = random_structure(
            rng, 1, 1, p.target_nodes, p.target_connections,
            p.target_recurrent_probability,
        )  # fmt: skip
        for _ in range(p.target_perturbations):
            w = w + rng.normal(0.0, p.target_sigma, w.shape)
        self.weights = w[None, :]
        self.relaxation = p.relaxation

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """y(x) for a 1-D array of inputs."""
        s = self.structure
        y = relax(
            self.weights, s.src, s.dst, s.n_nodes, s.first_free,
            x.reshape(1, -1, 1), self.relaxation, s.outputs,
        )  # fmt: skip
        return y[0, :, 0]


class Regression(Task):
    """Fitness 2 - mean |error| against the current of two random networks."""

    name = "regression"
    measure_meanings = {
        "target": ("the target function being learnt (1 or 2)", ""),
        "best_error_1": ("smallest mean absolute error on target 1", ""),
        "best_error_2": ("smallest mean absolute error on target 2", ""),
        "mean_error_1": ("population's mean absolute error on target 1", ""),
        "mean_error_2": ("population's mean absolute error on target 2", ""),
    }
    Params = RegressionParams
    controller_io = (1, 1)
    live_params = frozenset({"target"})
    transient = frozenset({"targets"})  # drawn once in setup, never changed

    def setup(self, world) -> None:
        p = self.params
        rng = self.rng if p.target_seed < 0 else np.random.default_rng(p.target_seed)
        self.targets = [Target(rng, p), Target(rng, p)]
        self._grid = np.linspace(-1.0, 1.0, p.samples)
        self._errors = np.full((2, world.n), np.nan)

    def attach(self, run) -> None:
        self.controller = run.controller

    def step(self, world, active) -> np.ndarray:
        p = self.params
        if p.sampling == "grid":
            x = self._grid
        else:
            x = self.rng.integers(-5000, 5000, p.samples) / 5000.0
        n = world.n
        y = self.controller.evaluate(np.broadcast_to(x[None, :, None], (n, len(x), 1)))
        for k, target in enumerate(self.targets):
            self._errors[k] = np.abs(y[:, :, 0] - target(x)[None, :]).mean(axis=1)
        return np.where(active, 2.0 - self._errors[p.target - 1], 0.0)

    def sample(self) -> dict[str, float]:
        e = self._errors
        return {
            "target": float(self.params.target),
            "best_error_1": float(e[0].min()),
            "best_error_2": float(e[1].min()),
            "mean_error_1": float(e[0].mean()),
            "mean_error_2": float(e[1].mean()),
        }

    def summary(self) -> dict[str, float]:
        return {
            "best error on target 1": float(self._errors[0].min()),
            "best error on target 2": float(self._errors[1].min()),
        }

    @classmethod
    def run_measures(cls, run) -> dict[str, float]:
        """Per training period k: generations until the best error on the
        trained target is at most `threshold` (the period's length when it
        never is) and the best error at the period's first generation; their
        means over the periods that return to a target trained before; the
        mean best error on the untrained target (forgetting)."""
        s = run.samples()
        threshold = run.scenario["task"].get("threshold", 0.05)
        return period_measures(
            s["target"], s["best_error_1"], s["best_error_2"], threshold
        )

    @classmethod
    def condition_measures(cls, runs) -> dict[str, float]:
        """The thesis's own comparison, within one condition's runs (§8.3):
        for each target, the median re-adaptation gain (generations to the
        threshold in its first period minus in its returning periods; > 0:
        re-learnt faster) and a two-sided Wilcoxon signed-rank p of the
        gains against 0 (paired: each run against itself)."""
        from scipy.stats import wilcoxon

        rows = [cls.run_measures(run) for run in runs]
        out: dict[str, float] = {}
        for t in (1, 2):
            gains = np.array(
                [
                    m[f"readaptation_gain_t{t}"]
                    for m in rows
                    if f"readaptation_gain_t{t}" in m
                ]
            )
            if len(gains) < 2:
                continue
            out[f"readaptation_gain_t{t}_median"] = float(np.median(gains))
            nonzero = gains[gains != 0]
            out[f"readaptation_gain_t{t}_wilcoxon_p"] = (
                float(wilcoxon(nonzero).pvalue) if len(nonzero) else 1.0
            )
        return out

    @classmethod
    def report_figures(cls, experiment, measures, out) -> list:
        """Thesis Fig. 8.2-8.3 analogues: best error per target per generation."""
        return _error_figures(experiment, out)


def periods(target: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) sample ranges over which the trained target is constant."""
    edges = np.flatnonzero(np.diff(target) != 0) + 1
    bounds = [0, *edges.tolist(), len(target)]
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def period_measures(target, best_1, best_2, threshold) -> dict[str, float]:
    """The measures of `Regression.run_measures` from the sampled columns."""
    best = np.stack([best_1, best_2])
    target = np.asarray(target).astype(int)
    out: dict[str, float] = {}
    returning_gens, returning_start = [], []
    seen: set[int] = set()
    other = []
    for k, (a, b) in enumerate(periods(target), start=1):
        t = int(target[a])
        err = best[t - 1, a:b]
        hit = np.flatnonzero(err <= threshold)
        gens = float(hit[0] + 1) if len(hit) else float(b - a)
        out[f"gens_to_threshold_p{k}"] = gens
        out[f"start_error_p{k}"] = float(err[0])
        if t in seen:
            returning_gens.append(gens)
            returning_start.append(float(err[0]))
        if k > 1:
            other.append(best[2 - t, a:b])
        seen.add(t)
    if returning_gens:
        out["returning_gens_to_threshold"] = float(np.mean(returning_gens))
        out["returning_start_error"] = float(np.mean(returning_start))
    if other:
        out["untrained_target_error"] = float(np.concatenate(other).mean())
    out.update(per_target_measures(target, best, threshold))
    return out


def per_target_measures(target, best, threshold) -> dict[str, float]:
    """The thesis's within-run comparison (§8.3), for each target t
    separately: generations to the threshold in t's first period and on
    average in the periods that return to t, their difference (> 0: t is
    re-learnt faster than it was first learnt), the best error at the start
    of returning periods and over every period trained on t."""
    out: dict[str, float] = {}
    for t in (1, 2):
        spans = [(a, b) for a, b in periods(target) if int(target[a]) == t]
        if not spans:
            continue
        gens, starts, trained = [], [], []
        for a, b in spans:
            err = best[t - 1, a:b]
            hit = np.flatnonzero(err <= threshold)
            gens.append(float(hit[0] + 1) if len(hit) else float(b - a))
            starts.append(float(err[0]))
            trained.append(err)
        out[f"first_gens_to_threshold_t{t}"] = gens[0]
        out[f"trained_error_t{t}"] = float(np.concatenate(trained).mean())
        if len(spans) > 1:
            back = float(np.mean(gens[1:]))
            out[f"returning_gens_to_threshold_t{t}"] = back
            out[f"readaptation_gain_t{t}"] = gens[0] - back
            out[f"returning_start_error_t{t}"] = float(np.mean(starts[1:]))
    return out


@hookimpl
def swarmkit_register_components():
    return [Regression]


def _error_figures(exp, out) -> list:
    import matplotlib.pyplot as plt

    from swarmkit.plots import save_figure

    conditions = [c for c in exp.conditions if exp.runs[c]]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k, ax in enumerate(axes, start=1):
        for c in conditions:
            series = np.stack([r.samples()[f"best_error_{k}"] for r in exp.runs[c]])
            q1, med, q3 = np.nanpercentile(series, [25, 50, 75], axis=0)
            x = np.arange(1, len(med) + 1)
            ax.plot(x, med, label=c)
            ax.fill_between(x, q1, q3, alpha=0.25, lw=0)
        first = exp.runs[conditions[0]][0].samples()["target"]
        for a, b in periods(first):
            if int(first[a]) == k:
                ax.axvspan(a + 0.5, b + 0.5, color="grey", alpha=0.12, lw=0)
        ax.set_yscale("log")
        ax.set_ylabel(f"best error, target {k}")
        ax.set_title(
            f"target {k} (shaded: generations trained on it); median, IQR", fontsize=9
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, frameon=False)
    axes[-1].set_xlabel("generation")
    fig.tight_layout()
    return save_figure(fig, out, "regression_errors")
