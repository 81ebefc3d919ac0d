"""Running the commands of the README and docs/ (see test_doc_commands).

Every command in the README and docs/ is run, so the docs cannot drift
from the tool.

The commands are extracted from the Markdown's bash (and plain) code
blocks and run in order, one sandbox per document, so a later command finds
the files an earlier one wrote. To fit in CI they are made small, and only
in these ways:

- `swarmkit run`: `--steps` capped per scenario (added when absent),
  `--replicates` capped at 2, `--jobs` set to 1 (the process pool and
  Dask are tested in test_experiment and test_progress) and at most 40
  recorded frames (so videos render quickly); every other option as
  written; `swarmkit report` without figures (they are tested elsewhere);
- placeholders (`SCENARIO.toml`, `RUN.h5`, `KIND`, ...) become real values,
  and `[optional parts]` of a synopsis are left out; a genome id becomes the
  best genome of the run the command names (a small run has other ids);
- `swarmkit view` without `--export` and `run --view` are started with
  `--no-browser` in a process of their own, asked for their page, and
  stopped with Ctrl-C, as a user would;
- `python benchmarks/...` (minutes each) and `pip install` are not run: the
  benchmark's own parser must accept the arguments, and an install must name
  extras and paths that exist;
- `python -m pytest` is this suite, and `sphinx-build` the documentation
  site's build, which test_docs_site runs: the arguments must be the ones
  it uses.

The documents run two at a time, each in a worker process of its own with
its own sandbox folder (the runs inside use one process each).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import tomllib
import traceback
import urllib.request
from pathlib import Path

from click.testing import CliRunner
from conftest import default_signals

import swarmkit
from swarmkit import testing
from swarmkit.cli import main

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL_BLOCKS = ("bash", "sh", "shell", "console", "")
# The documentation site's build as the README gives it (test_docs_site
# builds with these flags).
DOCS_BUILD_ARGS = ["-W", "-n", "docs", "site"]

#: steps a documented run is cut to, by scenario (a few generations each)
SMALL_STEPS = {
    "quickstart": 2000,
    "my-experiment": 2000,
    "selection-pressure": 2500,
    "selection-pressure-listen-and-evaluate": 2500,
    "selection-pressure-512": 2500,
    "collaborative-foraging": 2400,
    "odneat-navigation": 800,
    "odneat-collection": 800,
    "faea-regression": 8,  # generations: each evaluates 80 networks
    "faea-regression-code-ea": 8,
    "faea-swarm-cyclic": 3000,
}
MAX_REPLICATES = 2
FRAMES = 40
#: the run file the guide's `RUN.h5` stands for; long enough for the
#: `--step 10000` and `--start 50000 --stop 100000` in the guide
RUN_H5 = "runs/demo/quickstart-seed1.h5"
PLACEHOLDERS = {
    "SCENARIO.toml": "scenarios/quickstart.toml",
    "RUN.h5": RUN_H5,
    "KEY=VALUE": "evolution.selection.pressure=0.5",
    "KIND": "sensors",
    "DIR": "runs/somewhere",
}


def commands(doc: Path) -> list[str]:
    """The commands of `doc`'s shell code blocks, in order: continuation
    lines joined, prompts and comments dropped, `a && b` split."""
    found = []
    for lang, block in re.findall(r"```([\w{}-]*)\n(.*?)```", doc.read_text(), re.S):
        if lang not in SHELL_BLOCKS:
            continue
        for line in block.replace("\\\n", " ").splitlines():
            line = line.strip().removeprefix("$ ")
            if not re.match(r"(swarmkit|python|pip|sphinx-build)\b", line):
                continue  # output shown after a command
            for part in line.split("&&"):
                found.append(" ".join(shlex.split(part, comments=True)))
    return found


def synopsis_to_command(text: str) -> str:
    """`run SCENARIO.toml [--out DIR]` -> `run scenarios/quickstart.toml`."""
    text = re.sub(r"\s+\[[^\]]*\]", "", text)  # not ".[test]"
    return " ".join(PLACEHOLDERS.get(w, w) for w in text.split())


def shrink_run(args: list[str]) -> list[str]:
    """A `swarmkit run` cut to a few generations and at most 2 replicates."""
    stem = Path(args[1]).stem
    small = SMALL_STEPS[stem]
    out = list(args)
    if "--steps" in out:
        i = out.index("--steps") + 1
        out[i] = str(min(int(out[i]), small))
    else:
        out += ["--steps", str(small)]
    if "--replicates" in out:
        i = out.index("--replicates") + 1
        out[i] = str(min(int(out[i]), MAX_REPLICATES))
    if "--jobs" in out:
        out[out.index("--jobs") + 1] = "1"
    return [*out, "--set", f"record.frames={FRAMES}"]


def best_genome(run_file: str) -> str:
    evaluations = swarmkit.load(run_file).evaluations_frame()
    last = evaluations[evaluations.generation == evaluations.generation.max()]
    return str(int(last.sort_values("fitness").genome.iloc[-1]))


def with_real_genome(args: list[str]) -> list[str]:
    """A documented genome id replaced by one the (small) run has."""
    out = list(args)
    if out[0] == "network":
        out[2] = best_genome(out[1])
    if "--lineage" in out:
        out[out.index("--lineage") + 1] = best_genome(out[1])
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serve_and_stop(args: list[str], sandbox: Path) -> None:
    """A command that serves the viewer: started, its page fetched, Ctrl-C."""
    args = [a for a in args if a != "--no-browser"] + ["--no-browser"]
    if "--port" in args:
        args[args.index("--port") + 1] = str(free_port())
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmkit.cli", *args],
        cwd=sandbox,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=default_signals,
    )
    lines = []
    try:
        deadline = time.monotonic() + 120
        url = None
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if url is None and (m := re.search(r"(http://127\.0\.0\.1:\d+/)", line)):
                url = m.group(1)
                with urllib.request.urlopen(url, timeout=10) as page:
                    assert b"<canvas" in page.read()
            if "until Ctrl-C" in line and ("complete" in line or "view" not in args):
                break
            if "(Ctrl-C to stop)" in line and args[0] == "view":
                break
        assert url is not None, "".join(lines)
    finally:
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    assert proc.returncode in (0, 130), "".join(lines) + rest


def check_benchmark(args: list[str]) -> None:
    """`python [-m cProfile ...] benchmarks/x.py ARGS`: the parser accepts ARGS."""
    script = next(a for a in args if a.startswith("benchmarks/"))
    rest = args[args.index(script) + 1 :]
    spec = importlib.util.spec_from_file_location("bench", ROOT / script)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    try:
        module.parser().parse_args(rest)
    except SystemExit:
        raise AssertionError(f"{script} does not accept {' '.join(rest)}") from None


def check_install(args: list[str]) -> None:
    """`pip install -e ".[extra]" -e path`: the extras and paths exist."""
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    for target in (a for a in args[2:] if not a.startswith("-")):
        path, _, wanted = target.partition("[")
        assert (ROOT / path).exists(), target
        for extra in filter(None, wanted.rstrip("]").split(",")):
            assert extra in extras, f"{target}: no extra {extra!r}"


def check_docs_build(args: list[str]) -> None:
    """`sphinx-build ARGS`: the build test_docs_site runs."""
    assert args[1:] == DOCS_BUILD_ARGS, f"test_docs_site builds {DOCS_BUILD_ARGS}"


def run_swarmkit(args: list[str], sandbox: Path) -> None:
    if args[0] == "run":
        args = shrink_run(args)
    if args[0] == "report" and "--no-plots" not in args:
        args = [*args, "--no-plots"]  # figures: test_experiment, test_science
    args = with_real_genome(args)
    if (args[0] == "view" and "--export" not in args) or "--view" in args:
        serve_and_stop(args, sandbox)
        return
    result = CliRunner().invoke(main, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output


def prepare(doc: Path, sandbox: Path) -> None:
    """What a reader of `doc` has before its first command."""
    shutil.copytree(ROOT / "scenarios", sandbox / "scenarios")
    (sandbox / "benchmarks").symlink_to(ROOT / "benchmarks")
    readme_toml = re.search(
        r"```toml\n(.*?)```", (ROOT / "README.md").read_text(), re.S
    )
    (sandbox / "my-experiment.toml").write_text(readme_toml.group(1))
    if any("RUN.h5" in c for c in commands(doc) if c.startswith("swarmkit")):
        swarmkit.run(
            "scenarios/quickstart.toml",
            out="runs/demo",
            steps=100_000,
            overrides={"record.frames": FRAMES},
        )
    if doc.name == "reliability.md":  # its `swarmkit info runs/x/x-seed1.h5`
        swarmkit.run(testing.small_scenario(scenario__name="x"), out="runs/x")


def run_document(doc: str, sandbox: str) -> str | None:
    """Run every command of `doc` in the empty folder `sandbox`, in order;
    None if all worked, else which command failed, how, and its output."""
    os.environ["MPLBACKEND"] = "Agg"
    os.chdir(sandbox)
    doc_path, here = Path(doc), Path(sandbox)
    prepare(doc_path, here)
    for command in commands(doc_path):
        words = shlex.split(synopsis_to_command(command))
        try:
            if words[0] == "pip":
                check_install(words)
            elif words[:3] == ["python", "-m", "pytest"]:
                continue
            elif words[0] == "sphinx-build":
                check_docs_build(words)
            elif words[0] == "python":
                check_benchmark(words)
            else:
                run_swarmkit(words[1:], here)
        except BaseException as exc:  # noqa: BLE001 - reported to the test
            detail = "".join(traceback.format_exception(exc, limit=-3))
            return f"{doc_path.name}: `{command}` failed:\n{detail}"
    return None
