"""Files nobody should trust: crafted run files, experiment folders and
scenarios get one clean error naming the file and what is wrong — never a
traceback, never an import, never a path outside the folder."""

from __future__ import annotations

import contextlib
import csv
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarmkit
from swarmkit import RunFileError, ScenarioError, testing
from swarmkit.cli import main
from swarmkit.experiment import run_experiment
from swarmkit.scenario import load_scenario


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """A small experiment (two runs) whose files the tests corrupt."""
    folder = tmp_path_factory.mktemp("pristine") / "e"
    data = testing.small_scenario(scenario__steps=300)
    run_experiment(load_scenario(data), out=folder, replicates=2)
    return folder


def _datasets(f) -> list[str]:
    names = []
    f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
    return names


# -- mutations: each takes (h5py.File, draw) --------------------------------------


def drop_attribute(f, draw):
    key = draw(st.sampled_from(sorted(f.attrs)))
    del f.attrs[key]


def retype_attribute(f, draw):
    key = draw(st.sampled_from(sorted(f.attrs)))
    f.attrs[key] = draw(
        st.sampled_from(["text", -5, 2**62, 1.5, np.float64("nan"), b"\xff\xfe"])
    )


def drop_dataset(f, draw):
    del f[draw(st.sampled_from(sorted(_datasets(f))))]


def retype_dataset(f, draw):
    name = draw(st.sampled_from(sorted(_datasets(f))))
    del f[name]
    f[name] = draw(
        st.sampled_from(
            [np.array(["a", "b"], object), np.zeros((3, 3)), np.float32(1), np.ones(5)]
        )
    )


def huge_declared_shape(f, draw):
    names = [n for n in _datasets(f) if f[n].maxshape and f[n].maxshape[0] is None]
    ds = f[draw(st.sampled_from(sorted(names)))]
    ds.resize(2**40, axis=0)  # chunks stay unwritten: the file stays small


def bad_values(f, draw):
    name = draw(
        st.sampled_from(
            [
                "evaluations/robot",
                "evaluations/generation",
                "evaluations/genome",
                "lineage/genome",
                "lineage/robot",
                "lineage/birth_step",
                "genomes/offsets",
                "samples/step",
            ]
        )
    )
    ds = f[name]
    if 0 < ds.shape[0] < 10**6:  # not one a mutation already made huge
        value = draw(st.sampled_from([-1, 2**31 - 1, 10**12, 7]))
        data = ds[()]
        data[draw(st.integers(0, len(data) - 1))] = value
        ds[...] = data


def shorten_column(f, draw):
    name = draw(
        st.sampled_from(["evaluations/fitness", "lineage/robot", "samples/step"])
    )
    ds = f[name]
    if ds.shape[0]:
        ds.resize(ds.shape[0] - 1, axis=0)


def bad_edges(f, draw):
    edges = f["lineage/edges"]
    kind = draw(st.sampled_from(["unknown", "cycle", "self"]))
    if f["lineage/genome"].shape[0] > 10**6 or edges.shape[0] > 10**6:
        raise ValueError("made huge by another mutation")
    ids = f["lineage/genome"][()]
    if kind == "unknown":
        extra = np.array([[int(ids.max()) + 100, int(ids[0])]])
    elif kind == "self":
        extra = np.array([[int(ids[0]), int(ids[0])]])
    else:
        a, b = edges[0] if edges.shape[0] else (ids[0], ids[1])
        extra = np.array([[b, a]])
    n = edges.shape[0]
    edges.resize(n + 1, axis=0)
    edges[n:] = extra


def bad_scenario(f, draw):
    del f["scenario"]
    f["scenario"] = draw(
        st.sampled_from(
            [
                np.void(b"\xff\xfe\x00 not utf-8"),
                "this is = = not toml [[",
                "scenario = 5",
                "",
                b"\xc3\x28 invalid",
            ]
        )
    )


def bad_summary(f, draw):
    f["summary"].attrs["items collected"] = "lots"


MUTATIONS = [
    drop_attribute,
    retype_attribute,
    drop_dataset,
    retype_dataset,
    huge_declared_shape,
    bad_values,
    shorten_column,
    bad_edges,
    bad_scenario,
    bad_summary,
]


def _use_everything(path) -> None:
    """Everything a reader offers: it works or raises RunFileError/KeyError."""
    try:
        run = swarmkit.load(path)
    except RunFileError:
        return
    try:
        for name in (
            "swarm_fitness",
            "robot_fitness",
            "generations",
            "final_genome_ids",
            "final_genomes",
        ):
            getattr(run, name)
        run.samples()
        run.schedule()
        graph = run.phylogeny()
        for node in list(graph)[:3]:
            run.genome(node)
    except (RunFileError, KeyError):
        pass


def _cli_is_clean(*args) -> None:
    res = CliRunner().invoke(main, [str(a) for a in args])
    assert res.exit_code in (0, 1), (args, res.output, res.exception)
    if res.exception is not None:
        assert isinstance(res.exception, SystemExit), (args, res.exception)
    assert "Traceback" not in res.output, res.output


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_crafted_run_files_give_clean_errors_everywhere(pristine, tmp_path, data):
    work = Path(tempfile.mkdtemp(dir=tmp_path))
    folder = work / "e"
    shutil.copytree(pristine, folder)
    victim = folder / "base" / "rep-001.h5"
    mutations = data.draw(st.lists(st.sampled_from(MUTATIONS), min_size=1, max_size=3))
    with h5py.File(victim, "a") as f:
        for mutate in mutations:
            # a mutation may not apply to what earlier ones left
            with contextlib.suppress(  # IndexError: a dataset made scalar
                KeyError, ValueError, TypeError, IndexError, OverflowError, MemoryError
            ):
                mutate(f, data.draw)
    if data.draw(st.booleans()):
        raw = victim.read_bytes()
        victim.write_bytes(raw[: data.draw(st.integers(0, len(raw)))])
    _use_everything(victim)
    _cli_is_clean("info", victim)
    _cli_is_clean("phylogeny", victim)
    _cli_is_clean("phylogeny", victim, "--best")
    _cli_is_clean("phylogeny", victim, "--export", work / "tree.json")
    _cli_is_clean("network", victim, 0, "-o", work / "n.graphml")
    res = CliRunner().invoke(main, ["report", str(folder), "--no-plots"])
    # the good run is reported; the bad one is skipped and named, or it is
    # one a reader accepts
    assert res.exit_code == 0, (mutations, res.output, res.exception)
    assert "Traceback" not in res.output


def test_a_huge_declared_dataset_is_named(pristine, tmp_path):
    victim = tmp_path / "run.h5"
    shutil.copy(pristine / "base" / "rep-000.h5", victim)
    with h5py.File(victim, "a") as f:
        f["lineage/genome"].resize(2**40, axis=0)
    with pytest.raises(RunFileError, match="lineage/genome declares"):
        swarmkit.load(victim)


def test_a_lineage_cycle_and_unknown_parents_are_named(pristine, tmp_path):
    victim = tmp_path / "run.h5"
    for kind, message in (("cycle", "cycle"), ("unknown", "not in /lineage")):
        shutil.copy(pristine / "base" / "rep-000.h5", victim)
        with h5py.File(victim, "a") as f:
            bad_edges(f, lambda s, kind=kind: kind)
        with pytest.raises(RunFileError, match=message):
            swarmkit.load(victim)


def test_missing_status_and_bad_scenario_text(pristine, tmp_path):
    victim = tmp_path / "run.h5"
    shutil.copy(pristine / "base" / "rep-000.h5", victim)
    with h5py.File(victim, "a") as f:
        del f.attrs["status"]
    with pytest.raises(RunFileError, match="lacks the 'status' attribute"):
        swarmkit.load(victim)
    shutil.copy(pristine / "base" / "rep-000.h5", victim)
    with h5py.File(victim, "a") as f:
        del f["scenario"]
        f["scenario"] = np.void(b"\xff\xfe not utf-8")
    with pytest.raises(RunFileError, match="/scenario"):
        swarmkit.load(victim)


def test_reading_a_run_file_never_imports_what_it_names(pristine, tmp_path):
    """A module beside the file, on the path, named by the file: never run."""
    marker = tmp_path / "IMPORTED"
    (tmp_path / "evil_module.py").write_text(
        f"open({str(marker)!r}, 'w').write('ran')\n"
    )
    folder = tmp_path / "e"
    shutil.copytree(pristine, folder)
    for run in (folder / "base").glob("*.h5"):
        with h5py.File(run, "a") as f:
            text = f["scenario"][()].decode()
            text = text.replace("plugins = []", 'plugins = ["evil_module"]')
            del f["scenario"]
            f["scenario"] = text
    toml = (folder / "experiment.toml").read_text()
    (folder / "experiment.toml").write_text(
        toml.replace("plugins = []", 'plugins = ["evil_module"]')
    )
    run = folder / "base" / "rep-000.h5"
    for args in (
        ["info", run],
        ["phylogeny", run],
        ["network", run, "0", "-o", tmp_path / "n.graphml"],
        ["report", folder, "--no-plots"],
    ):
        done = subprocess.run(
            [sys.executable, "-m", "swarmkit.cli", *map(str, args)],
            cwd=tmp_path,  # the module is importable from here
            capture_output=True,
            text=True,
            timeout=120,
            env={**os.environ, "PYTHONPATH": str(tmp_path)},
        )
        assert "Traceback" not in done.stderr, done.stderr
        assert not marker.exists(), f"{args[0]} imported a module a file names"


def test_scenario_names_cannot_leave_the_output_folder(small, tmp_path):
    for name in ("../x", "/abs/path", "a/b", "..", ".hidden", "x" * 101, ""):
        small["scenario"]["name"] = name
        with pytest.raises(ScenarioError, match="scenario.name"):
            load_scenario(small)
    small["scenario"]["name"] = "ok_name-1.2"
    path = swarmkit.run(small, out=tmp_path)
    assert path.parent == tmp_path


def test_an_index_entry_outside_the_experiment_is_refused(pristine, tmp_path):
    folder = tmp_path / "e"
    shutil.copytree(pristine, folder)
    outside = tmp_path / "outside.h5"
    shutil.copy(folder / "base" / "rep-000.h5", outside)
    index = folder / "index.csv"
    rows = list(csv.DictReader(index.open()))
    rows[1]["file"] = "../outside.h5"
    rows.append({**rows[0], "file": str(outside), "replicate": "2"})
    with index.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    res = CliRunner().invoke(main, ["report", str(folder), "--no-plots"])
    assert res.exit_code == 0, res.output
    assert "1 complete runs, 2 skipped" in res.output
    assert "skipped ../outside.h5: the index names a file outside" in res.output
    exp = swarmkit.load_experiment(folder)
    assert [str(r.path) for rs in exp.runs.values() for r in rs] == [
        str(folder / "base" / "rep-000.h5")
    ]


def test_a_fifo_or_a_device_is_refused_at_once(tmp_path):
    fifo = tmp_path / "scenario.toml"
    os.mkfifo(fifo)
    start = time.monotonic()
    for command in (["validate", fifo], ["run", fifo], ["info", fifo]):
        res = CliRunner().invoke(main, [str(c) for c in command])
        assert res.exit_code == 1 and "not a regular file" in res.output, res.output
    res = CliRunner().invoke(main, ["info", "/dev/null"])
    assert res.exit_code == 1 and "not a regular file" in res.output
    assert time.monotonic() - start < 10


@pytest.mark.parametrize(
    "override, key, message",
    [
        ("robot.count=1000000000", "robot.count", "need about"),
        ("world.width=inf", "world.width", "finite"),
        ("robot.radius=300", "robot.radius", "does not fit"),
        ("robot.count=2000", "robot.count", "at most about"),
        ("scenario.seed=18446744073709551616", "scenario.seed", "18446744073709551615"),
        ("scenario.seed=-1", "scenario.seed", "[0, "),
        ("world.items.radius=nan", "world.items.radius", "nan"),
    ],
)
def test_validate_refuses_what_cannot_run(override, key, message):
    quick = Path(__file__).resolve().parent.parent / "scenarios" / "quickstart.toml"
    res = CliRunner().invoke(main, ["validate", str(quick), "--set", override])
    assert res.exit_code == 1, res.output
    assert f"quickstart.toml: {key}: " in res.output and message in res.output
    assert len(res.output.strip().splitlines()) == 1  # one paragraph


def test_the_largest_seed_runs(small, tmp_path):
    small["scenario"]["seed"] = 2**64 - 1
    run = swarmkit.load(swarmkit.run(small, out=tmp_path, steps=60))
    assert run.attrs["seed"] == 2**64 - 1 and run.status == "complete"


def test_an_empty_scenario_is_refused(tmp_path):
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    res = CliRunner().invoke(main, ["validate", str(empty)])
    assert res.exit_code == 1 and "is empty" in res.output


def test_a_run_time_failure_names_the_file_and_the_key(small, tmp_path):
    small["scenario"]["plugins"] = ["failing_plugin"]
    small["task"] = {"type": "failing-task", "at_step": 40}
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(small))
    res = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path)])
    assert res.exit_code == 1
    assert f"{path}: task: the run failed in task 'failing-task'" in res.output


@pytest.fixture
def silent_listener():
    """A TCP port that accepts connections and never says a word."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    held = []

    def accept():
        while True:
            try:
                held.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    server.close()


def test_a_dask_listener_that_never_answers_fails_within_the_timeout(
    tmp_path, silent_listener
):
    pytest.importorskip("distributed")
    data = testing.small_scenario(scenario__replicates=2, scenario__steps=50)
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(data))
    start = time.monotonic()
    res = CliRunner().invoke(
        main, ["run", str(path), "--executor", "dask", "--scheduler", silent_listener,
               "--out", str(tmp_path / "e")],
    )  # fmt: skip
    assert time.monotonic() - start < 15
    assert res.exit_code == 1 and "never answered" in res.output, res.output


@pytest.mark.parametrize("address", ["garbage", "tcp://", "tcp://host:notaport"])
def test_a_malformed_dask_address_is_one_clear_error(tmp_path, address):
    pytest.importorskip("distributed")
    data = testing.small_scenario(scenario__replicates=2, scenario__steps=50)
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(data))
    res = CliRunner().invoke(
        main, ["run", str(path), "--executor", "dask", "--scheduler", address,
               "--out", str(tmp_path / "e")],
    )  # fmt: skip
    assert res.exit_code == 1, res.output
    assert "is not a Dask scheduler address" in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
