"""Every command in the README and docs/ runs (see doc_commands for how
they are made small), so the docs cannot drift from the tool."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

from doc_commands import DOCS, ROOT, commands, run_document

#: the longest first, so two workers finish together
ORDER = ["user-guide.md", "reproduction-ch7.md", "reproduction-ch8.md"]


def test_commands_are_found_in_every_document_that_shows_some():
    every = {doc.name: commands(doc) for doc in DOCS}
    assert "swarmkit run scenarios/quickstart.toml" in every["README.md"]
    assert any(c.startswith("swarmkit report") for c in every["reproduction-ch5.md"])
    assert sum(len(c) for c in every.values()) >= 60
    joined = commands(ROOT / "docs" / "reproduction-ch5.md")[0]
    assert joined.endswith("--jobs 2 --out runs/selection-pressure-150k")


def test_every_documented_command_runs(tmp_path):
    docs = [d for d in DOCS if commands(d)]
    docs.sort(key=lambda d: ORDER.index(d.name) if d.name in ORDER else len(ORDER))
    sandboxes = [tmp_path / d.stem for d in docs]
    for s in sandboxes:
        s.mkdir()
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=spawn) as pool:
        failures = pool.map(run_document, map(str, docs), map(str, sandboxes))
        failures = [f for f in failures if f]
    assert not failures, "\n\n".join(failures)


def test_a_documented_command_that_does_not_work_is_reported(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # run_document changes into its sandbox
    monkeypatch.setenv("MPLBACKEND", "Agg")
    wrong = {
        "option.md": "swarmkit plugins --kind sensors\n"
        "swarmkit run SCENARIO.toml --no-such-option",
        "bench.md": "python benchmarks/step_throughput.py --sizes many",
        "extra.md": 'pip install -e ".[no-such-extra]"',
    }
    reasons = {}
    for name, text in wrong.items():
        doc = tmp_path / name
        doc.write_text(f"```bash\n{text}\n```\n")
        (tmp_path / doc.stem).mkdir()
        reasons[name] = run_document(str(doc), str(tmp_path / doc.stem))
    assert (
        "`swarmkit run SCENARIO.toml --no-such-option` failed" in reasons["option.md"]
    )
    assert "No such option '--no-such-option'" in reasons["option.md"]
    assert "does not accept --sizes many" in reasons["bench.md"]
    assert "no extra 'no-such-extra'" in reasons["extra.md"]
