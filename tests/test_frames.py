"""Run files and experiments as tidy pandas DataFrames."""

from __future__ import annotations

import csv
import sys

import numpy as np
import pytest

import swarmkit
from swarmkit import SwarmkitError, testing
from swarmkit.report import write_report

pd = pytest.importorskip("pandas")
AXIS = "evolution.selection.pressure"


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    data = testing.small_scenario(scenario__steps=600)
    data["sweep"] = {AXIS: [0.0, 1.0]}
    return swarmkit.run_experiment(
        data, out=tmp_path_factory.mktemp("exp") / "e", replicates=2
    )


def test_samples_and_evaluations_frames_are_the_files_numbers(experiment):
    run = experiment.runs[experiment.conditions[0]][0]
    frame = run.samples_frame()
    samples = run.samples()
    steps = samples.pop("step")
    assert list(frame.columns) == ["step", "measure", "value"]
    assert len(frame) == len(steps) * len(samples)
    for name, values in samples.items():
        part = frame[frame.measure == name]
        assert part.step.tolist() == steps.tolist()
        np.testing.assert_array_equal(part.value.to_numpy(), values)
    ev = run.evaluations_frame()
    assert list(ev.columns) == ["robot", "generation", "genome", "fitness", "step"]
    assert ev.fitness.sum() == pytest.approx(np.nansum(run.robot_fitness))


def test_measures_frame_is_tidy_with_the_factors_as_columns(experiment, tmp_path):
    frame = experiment.measures_frame()
    assert {"condition", AXIS, "replicate", "seed", "file", "measure", "value"} <= set(
        frame.columns
    )
    assert sorted(frame[AXIS].unique()) == [0.0, 1.0]  # numbers, not strings
    assert sorted(frame.replicate.unique()) == [0, 1]
    runs = frame.groupby("file").measure.count()
    assert len(runs) == 4 and runs.nunique() == 1  # every run, every measure
    # the same numbers as the report's measures.csv
    write_report(experiment.folder, out=tmp_path, plots=False)
    with (tmp_path / "measures.csv").open() as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        mine = frame[frame.file == row["file"]].set_index("measure").value
        for name, value in mine.items():
            assert float(row[name]) == pytest.approx(value, nan_ok=True)


def test_without_pandas_the_error_says_how_to_get_it(experiment, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    run = experiment.runs[experiment.conditions[0]][0]
    with pytest.raises(SwarmkitError, match=r"pip install 'swarmkit\[pandas\]'"):
        run.samples_frame()
