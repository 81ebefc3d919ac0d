"""Experiments read back: runs by condition, online measures, statistics.

`load_experiment(folder)` reads an experiment folder (see
`swarmkit.experiment`); `write_report` computes the thesis's online measures
per run (`swarmkit.metrics`), a median / interquartile table per condition
and the pairwise two-sided Mann–Whitney U tests, and writes them as CSV
(and as figures with the `plot` extra).

Runs of different lengths are aligned by truncating every run to the
shortest one's generation count (the report says so); incomplete runs and
unreadable files are skipped, named and counted.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from . import metrics
from .errors import RunFileError, SwarmkitError
from .experiment import index_entry_path, read_index
from .store import RunData
from .store.reader import MAX_SCENARIO_BYTES, check_regular_file


class Experiment:
    """The runs of one experiment folder, grouped by condition.

    Attributes: `folder`, `scenario` (the experiment's resolved scenario,
    a dict), `axes` (sweep keys), `conditions` (labels, in grid order),
    `runs` (label -> list of `RunData`, complete runs only), `skipped`
    (list of (file, reason)), `generations` (the common generation count),
    `lengths` (label -> generation count of each run).
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        marker = self.folder / "experiment.toml"
        if not marker.exists():
            raise SwarmkitError(
                f"{self.folder}: not an experiment folder (no experiment.toml); "
                f"run one with swarmkit run SCENARIO --replicates N."
            )
        self.scenario = _read_experiment_toml(marker)
        sweep = self.scenario.get("sweep", {})
        self.axes = list(sweep) if isinstance(sweep, dict) else []
        try:
            rows = read_index(self.folder)
        except (OSError, csv.Error) as exc:
            raise SwarmkitError(
                f"{self.folder / 'index.csv'}: cannot be read ({exc})."
            ) from None
        self.conditions: list[str] = []
        self.values: dict[str, dict[str, str]] = {}
        self.runs: dict[str, list[RunData]] = {}
        self.skipped: list[tuple[str, str]] = []
        for row in rows:
            label = row["condition"]
            if label not in self.runs:
                self.conditions.append(label)
                self.runs[label] = []
                self.values[label] = {k: row.get(k, "") for k in self.axes}
            path = index_entry_path(self.folder, row["file"])
            if path is None:
                self.skipped.append(
                    (row["file"], "the index names a file outside the experiment")
                )
                continue
            try:
                run = RunData(path)
            except RunFileError as exc:
                self.skipped.append((row["file"], str(exc).split(": ", 1)[-1]))
                continue
            if run.status != "complete":
                self.skipped.append((row["file"], f"status {run.status}"))
                continue
            problem = _unusable(run, self.task_class(), self.strategy_class())
            if problem:
                self.skipped.append((row["file"], problem))
                continue
            self.runs[label].append(run)
        self.lengths = {
            c: [len(r.swarm_fitness) for r in rs] for c, rs in self.runs.items()
        }
        all_lengths = [n for ns in self.lengths.values() for n in ns]
        self.generations = min(all_lengths) if all_lengths else 0

    @property
    def truncated(self) -> bool:
        """Whether some runs have more generations than `generations`."""
        return any(n > self.generations for ns in self.lengths.values() for n in ns)

    def swarm_fitness(self, condition: str) -> np.ndarray:
        """(runs, generations) swarm fitness of a condition, aligned."""
        g = self.generations
        runs = self.runs[condition]
        if not runs:
            return np.zeros((0, g))
        return np.stack([r.swarm_fitness[:g] for r in runs])

    def measures_frame(self, budget: float = 0.9, target_frac: float = 0.75):
        """Every run's measures as a tidy pandas DataFrame: condition, one
        column per sweep factor, replicate, seed, file, measure, value."""
        from .frames import measures_frame

        return measures_frame(self, run_measures(self, budget, target_frac)[0])

    def task_class(self):
        """The class of the experiment's task (None if it is not registered)."""
        return self.component_class("task", "task")

    def strategy_class(self):
        """The class of the experiment's strategy (None if not registered)."""
        return self.component_class("strategy", "evolution")

    def component_class(self, kind: str, table: str):
        """The class the scenario's `[table] type` names, or None."""
        found = self.__dict__.setdefault("_classes", {})
        if table not in found:
            found[table] = self._find(kind, table)
        return found[table]

    def _find(self, kind: str, table: str):
        from .plugins import build_registry, make_manager

        meta = self.scenario.get("scenario", {})
        block = meta.get("block", ()) if isinstance(meta, dict) else ()
        try:
            # installed plugins only: a module the folder names is never imported
            registry = build_registry(make_manager((), [str(b) for b in block]))
            return registry.get(kind, str(self.scenario[table]["type"])).cls
        except (KeyError, TypeError, SwarmkitError):
            return None

    def measures(
        self, budget: float = 0.9, target_frac: float = 0.75
    ) -> tuple[dict[str, dict[str, np.ndarray]], float]:
        """Per condition, the four online measures of each run; and the target."""
        groups = {c: self.swarm_fitness(c) for c in self.conditions if self.runs[c]}
        if not groups or self.generations == 0:
            raise SwarmkitError(
                f"{self.folder}: no complete run with at least one generation to "
                f"report on ({len(self.skipped)} skipped)."
            )
        target = metrics.target_of(groups, target_frac)
        return (
            {c: metrics.online_measures(f, target, budget) for c, f in groups.items()},
            target,
        )


def _unusable(run: RunData, *classes) -> str:
    """Why a readable run cannot enter the report ('' if it can): its
    fitness, and the measures of `classes` (the task, the strategy)."""
    try:
        fitness = run.swarm_fitness
        for cls in classes:
            if cls is not None:
                cls.run_measures(run)
    except RunFileError as exc:
        return str(exc).split(": ", 1)[-1]
    except Exception as exc:  # crafted contents a task's measures cannot use
        return f"its data cannot be measured ({type(exc).__name__}: {exc})"
    if not np.isfinite(fitness).all():
        return "its swarm fitness holds NaN or infinite values"
    if len(fitness) == 0:
        return "no generation was completed by every robot"
    return ""


def _read_experiment_toml(path: Path) -> dict:
    import tomllib

    try:
        check_regular_file(path, "experiment scenario")
        if path.stat().st_size > MAX_SCENARIO_BYTES:
            raise SwarmkitError(f"{path}: is larger than any scenario (16 MiB).")
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except RunFileError as exc:
        raise SwarmkitError(str(exc)) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SwarmkitError(
            f"{path}: cannot be read as the experiment's scenario ({exc})."
        ) from None


def load_experiment(folder) -> Experiment:
    """Read an experiment folder."""
    return Experiment(folder)


def run_measures(exp, budget: float = 0.9, target_frac: float = 0.75):
    """Per condition, measure name -> one value per run (the four online
    measures and the task's own); and the target. See `Experiment.measures`."""
    per_condition, target = exp.measures(budget, target_frac)
    for cls in (exp.task_class(), exp.strategy_class()):
        if cls is None:
            continue
        for c in per_condition:  # the component's own measures, by its contract
            rows = [cls.run_measures(run) for run in exp.runs[c]]
            for key in dict.fromkeys(k for row in rows for k in row):
                per_condition[c][key] = np.array([row.get(key, np.nan) for row in rows])
    return per_condition, target


def write_report(
    folder,
    *,
    budget: float = 0.9,
    target_frac: float = 0.75,
    out=None,
    plots=None,
    correction: str = "holm",
    full: bool = False,
) -> tuple[str, Path]:
    """Compute the report of an experiment; return (text, report folder).

    Writes `measures.csv` (one row per run), `summary.csv` (median and
    quartiles per condition and measure), `mann_whitney.csv` (every pair of
    conditions per measure: U, p, p adjusted by `correction` — "holm",
    "bh" or "none" — within each measure, Vargha–Delaney A12 and its label)
    and, if matplotlib is installed and `plots` is not False,
    `swarm_fitness.png/.pdf` and `measures.png/.pdf`. The text lists the
    significant comparisons only unless `full`.
    """
    if correction not in metrics.CORRECTIONS:
        raise SwarmkitError(
            f"unknown correction {correction!r}; use one of "
            f"{', '.join(metrics.CORRECTIONS)}"
        )
    exp = load_experiment(folder)
    per_condition, target = run_measures(exp, budget, target_frac)
    task = exp.task_class()
    by_condition: dict[str, dict[str, float]] = {}
    if task is not None:
        for c in per_condition:
            by_condition[c] = task.condition_measures(exp.runs[c])
    out = Path(out) if out is not None else exp.folder / "report"
    out.mkdir(parents=True, exist_ok=True)
    sampled = any(r.fitness_is_sampled for rs in exp.runs.values() for r in rs)
    unit = "sample" if sampled else "generation"  # odNEAT: eq. 7.4 per sample
    lines = [
        f"experiment {exp.folder}: {len(exp.conditions)} conditions, "
        f"{sum(len(r) for r in exp.runs.values())} complete runs"
        + (f", {len(exp.skipped)} skipped" if exp.skipped else ""),
        f"{unit}s {exp.generations}"
        + (" (swarm fitness sampled by the strategy)" if sampled else "")
        + (" (runs truncated to the shortest)" if exp.truncated else ""),
        f"budget {budget:g} (b = {unit} "
        f"{metrics.budget_index(exp.generations, budget)}), target "
        f"{target_frac:g} x max = {target:g}",
    ]
    for file, reason in exp.skipped:
        lines.append(f"  skipped {file}: {reason}")
    _write_measures(out / "measures.csv", exp, per_condition)
    summary = _summary(per_condition)
    _write_rows(out / "summary.csv", summary)
    lines += ["", _format_summary(summary)]
    tests = _tests(per_condition, correction)
    _write_rows(out / "mann_whitney.csv", tests)
    lines += ["", _format_tests(tests, full)]
    if len(exp.axes) >= 2:  # a factorial sweep: each factor, the others pooled
        factors = _factor_tests(exp, per_condition, correction)
        _write_rows(out / "factors.csv", factors)
        lines += ["", _format_factors(factors)]
    if any(by_condition.values()):
        rows = [{"condition": c, **m} for c, m in by_condition.items()]
        _write_rows(out / "conditions.csv", rows)
        lines += [
            "",
            "per condition: "
            + "; ".join(
                f"{r['condition']}: "
                + ", ".join(f"{k} = {v:.4g}" for k, v in r.items() if k != "condition")
                for r in rows
            ),
        ]
    if plots is not False:
        try:
            from .plots import plot_experiment
        except ImportError:
            if plots:
                raise SwarmkitError(
                    "figures need the plot extra: pip install 'swarmkit[plot]'"
                ) from None
        else:
            files = plot_experiment(exp, per_condition, target, budget, out, tests)
            for cls in (task, exp.strategy_class()):
                if cls is not None:
                    files += cls.report_figures(exp, per_condition, out)
            lines += ["", "figures: " + ", ".join(str(f) for f in files)]
    lines.append(
        f"CSV: {out / 'measures.csv'}, {out / 'summary.csv'}, "
        f"{out / 'mann_whitney.csv'}"
    )
    return "\n".join(lines), out


def _write_measures(path, exp, per_condition):
    rows = []
    for c, m in per_condition.items():
        for i, run in enumerate(exp.runs[c]):
            row = {
                "condition": c,
                "file": str(run.path.relative_to(exp.folder)),
                "seed": run.attrs["seed"],
            }
            row.update(exp.values[c])
            row.update({k: float(v[i]) for k, v in m.items()})
            rows.append(row)
    _write_rows(path, rows)


def _summary(per_condition) -> list[dict]:
    rows = []
    for c, m in per_condition.items():
        for k in m:
            q1, med, q3 = metrics.quartiles(m[k][np.isfinite(m[k])])
            lo, hi = metrics.median_ci(m[k])
            rows.append(
                {
                    "condition": c,
                    "measure": k,
                    "runs": len(m[k]),
                    "median": med,
                    "median_ci95_low": lo,
                    "median_ci95_high": hi,
                    "q1": q1,
                    "q3": q3,
                    "iqr": q3 - q1,
                }
            )
    return rows


def _tests(per_condition, correction: str = "holm") -> list[dict]:
    """Every pair of conditions per measure: Mann–Whitney U, p, p adjusted
    within the measure's family of comparisons, Vargha–Delaney A12."""
    rows = []
    for k in next(iter(per_condition.values())):
        samples = {c: m[k][np.isfinite(m[k])] for c, m in per_condition.items()}
        pairs = metrics.pairwise_mann_whitney(samples)
        adjusted = metrics.adjust_pvalues([p for *_, p in pairs], correction)
        for (a, b, u, p), q in zip(pairs, adjusted, strict=True):
            effect = metrics.a12(samples[a], samples[b])
            rows.append(
                {
                    "measure": k,
                    "a": a,
                    "b": b,
                    "U": u,
                    "p": p,
                    "p_adjusted": q,
                    "correction": correction,
                    "A12": effect,
                    "effect": metrics.a12_magnitude(effect),
                    "significant": bool(q < metrics.SIGNIFICANCE),
                }
            )
    return rows


def _factor_tests(exp, per_condition, correction: str) -> list[dict]:
    """For each sweep factor, its levels compared pairwise with the runs of
    every other factor's levels pooled (a main-effect view of a factorial
    sweep; the full condition-by-condition table is mann_whitney.csv)."""
    rows = []
    for axis in exp.axes:
        levels: dict[str, list[str]] = {}
        for c in per_condition:
            levels.setdefault(str(exp.values[c].get(axis, "")), []).append(c)
        if len(levels) < 2:
            continue
        for k in next(iter(per_condition.values())):
            pooled = {
                lv: np.concatenate([per_condition[c][k] for c in cs])
                for lv, cs in levels.items()
            }
            pooled = {lv: v[np.isfinite(v)] for lv, v in pooled.items()}
            pairs = metrics.pairwise_mann_whitney(pooled)
            adjusted = metrics.adjust_pvalues([p for *_, p in pairs], correction)
            for (a, b, u, p), q in zip(pairs, adjusted, strict=True):
                effect = metrics.a12(pooled[a], pooled[b])
                rows.append({
                    "factor": axis, "measure": k, "a": a, "b": b,
                    "runs_a": len(pooled[a]), "runs_b": len(pooled[b]),
                    "median_a": metrics.quartiles(pooled[a])[1],
                    "median_b": metrics.quartiles(pooled[b])[1],
                    "U": u, "p": p, "p_adjusted": q, "A12": effect,
                    "effect": metrics.a12_magnitude(effect),
                    "significant": bool(q < metrics.SIGNIFICANCE),
                })  # fmt: skip
    return rows


def _format_factors(rows) -> str:
    if not rows:
        return ""
    out = ["per factor (its levels compared, the other factors pooled; factors.csv):"]
    for r in rows:
        mark = "*" if r["significant"] else " "
        out.append(
            f"  {r['factor']}  {r['measure']:<6} {r['a']} vs {r['b']}: median "
            f"{r['median_a']:.4g} vs {r['median_b']:.4g}, adj p = "
            f"{r['p_adjusted']:.3g}, A12 = {r['A12']:.2f} {mark}"
        )
    return "\n".join(out)


def _write_rows(path: Path, rows: list[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _format_summary(rows) -> str:
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    measures = list(dict.fromkeys(r["measure"] for r in rows))
    cells = {(r["condition"], r["measure"]): r for r in rows}
    width = max(12, *(len(c) for c in conditions))
    out = []
    for start in range(0, len(measures), 4):  # four measures per table
        group = measures[start : start + 4]
        if out:
            out.append("")
        col = max(24, *(len(k) + 2 for k in group))  # no name is cut
        out.append(
            f"{'condition':<{width}} runs" + "".join(f"  {k:>{col}}" for k in group)
        )
        out.append(
            f"{'':<{width}}     " + "".join(f"  {'median [IQR]':>{col}}" for _ in group)
        )
        for c in conditions:
            line = f"{c:<{width}} {cells[(c, group[0])]['runs']:>4}"
            for k in group:
                cell = cells[(c, k)]
                text = f"{cell['median']:.4g} [{cell['q1']:.4g}, {cell['q3']:.4g}]"
                line += f"  {text:>{col}}"
            out.append(line)
    return "\n".join(out)


def _format_tests(rows, full: bool = False) -> str:
    if not rows:
        return "Mann-Whitney U: a single condition, nothing to compare."
    correction = rows[0]["correction"]
    named = {"holm": "Holm", "bh": "Benjamini-Hochberg", "none": "no"}[correction]
    shown = rows if full else [r for r in rows if r["significant"]]
    n_sig = sum(r["significant"] for r in rows)
    out = [
        f"Mann-Whitney U, two-sided, {named} correction within each measure; "
        f"A12: Vargha-Delaney effect size (P(a > b))",
        f"{n_sig} of {len(rows)} comparisons significant (* adjusted p < "
        f"{metrics.SIGNIFICANCE})"
        + ("" if full or not n_sig else "; those are listed below")
        + ("" if full else " (every comparison: mann_whitney.csv, or --full)"),
    ]
    width = max((len(f"{r['a']} vs {r['b']}") for r in shown), default=0)
    for r in shown:
        mark = "*" if r["significant"] else " "
        pair = f"{r['a']} vs {r['b']}"
        out.append(
            f"  {r['measure']:<6} {pair:<{width}}  U = {r['U']:<7g} p = {r['p']:<9.3g}"
            f" adj = {r['p_adjusted']:<9.3g} A12 = {r['A12']:.2f} {r['effect']:<10} "
            f"{mark}"
        )
    return "\n".join(out)
