"""The example notebook runs as written, in a real Jupyter kernel (nbclient),
from a copy of the repository's layout (the notebook reads
../../scenarios/quickstart.toml, as it does when opened in examples/notebooks)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "examples" / "notebooks" / "sweep-to-figure.ipynb"


def test_the_committed_notebook_has_no_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)


def test_the_example_notebook_runs_a_sweep_analyses_and_plots_it(tmp_path):
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios")
    here = tmp_path / "examples" / "notebooks"
    here.mkdir(parents=True)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": here}}
    )
    client.execute()  # raises CellExecutionError, with the cell, if one fails
    text = "\n".join(
        o.get("text", "") + str(o.get("data", {}).get("text/plain", ""))
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
    )
    assert "{'pressure=0.0': 3, 'pressure=0.5': 3, 'pressure=1.0': 3}" in text
    assert "Holm-adjusted p" in text and "A12 =" in text
    assert "warn" not in text.lower()
    out = here / "runs" / "notebook-sweep"
    assert len(list(out.glob("pressure=*/rep-*.h5"))) == 9
    for suffix in ("pdf", "png"):
        assert (out / f"swarm-fitness.{suffix}").stat().st_size > 10_000
