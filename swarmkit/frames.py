"""Run files and experiments as pandas DataFrames, in tidy long format.

One row per observation, one column per variable, so that a groupby, a
seaborn plot or a statistics package needs no reshaping: sampled measures
(`step`, `measure`, `value`), evaluations (one row per robot evaluation),
and an experiment's per-run measures (`condition`, the sweep factors as
columns, `replicate`, `seed`, `file`, `measure`, `value`). pandas is an
optional extra: `pip install 'swarmkit[pandas]'`.
"""

from __future__ import annotations

import numpy as np

from .errors import SwarmkitError


def pandas():
    """The pandas module, or a one-paragraph error saying how to get it."""
    try:
        import pandas as pd
    except ImportError:
        raise SwarmkitError(
            "tables as DataFrames need pandas, an optional extra: "
            "pip install 'swarmkit[pandas]'"
        ) from None
    return pd


def samples_frame(run):
    """A run's sampled measures: columns step, measure, value."""
    pd = pandas()
    samples = run.samples()
    steps = samples.pop("step")
    parts = [
        pd.DataFrame({"step": steps, "measure": name, "value": values})
        for name, values in samples.items()
    ]
    if not parts:
        return pd.DataFrame({"step": [], "measure": [], "value": []})
    return pd.concat(parts, ignore_index=True)


def evaluations_frame(run):
    """A run's evaluations: robot, generation, genome, fitness, step."""
    pd = pandas()
    e = run._eval
    return pd.DataFrame(
        {k: np.asarray(e[k]) for k in ("robot", "generation", "genome", "fitness",
                                        "step")}
    )  # fmt: skip


def measures_frame(experiment, per_condition: dict):
    """Per-run measures of an experiment (see `Experiment.measures_frame`)."""
    pd = pandas()
    rows = []
    for c, measures in per_condition.items():
        factors = {k: _number(v) for k, v in experiment.values[c].items()}
        for i, run in enumerate(experiment.runs[c]):
            base = {"condition": c, **factors,
                    "replicate": _replicate(run), "seed": str(run.attrs["seed"]),
                    "file": str(run.path.relative_to(experiment.folder))}  # fmt: skip
            for name, values in measures.items():
                rows.append({**base, "measure": name, "value": float(values[i])})
    return pd.DataFrame(rows)


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return text


def _replicate(run) -> int:
    stem = run.path.stem  # rep-003
    return int(stem.split("-")[-1]) if stem.startswith("rep-") else 0
