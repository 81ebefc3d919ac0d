"""What the fault tests share: shortened scenarios, runs in child
processes that fault on purpose (tests/fault_child.py) or run the CLI,
and the comparison of two run files' datasets."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import default_signals

from swarmkit.testing import datasets

ROOT = Path(__file__).resolve().parent.parent
CHILD = [sys.executable, str(Path(__file__).with_name("fault_child.py"))]


def short(path, steps, every, sample=50, *extra):
    return (
        ROOT / path,
        steps,
        [
            f"scenario.steps={steps}",
            f"scenario.sample_every={sample}",
            f"scenario.checkpoint_every={every}",
            *extra,
        ],
    )


#: every shipped scenario, shortened, and the example plugin's scenario (a
#: third-party sensor and selection, found through their entry point)
SHORT = {
    "quickstart": short("scenarios/quickstart.toml", 3000, 700),
    "selection-pressure": short("scenarios/selection-pressure.toml", 4000, 900),
    "collaborative-foraging": short("scenarios/collaborative-foraging.toml", 2400, 700),
    "faea-regression": short(
        "scenarios/faea-regression.toml",
        45,
        10,
        1,
        "task.samples=50",
        "schedule.0.every=10",
    ),  # fmt: skip
    "faea-swarm-cyclic": short(
        "scenarios/faea-swarm-cyclic.toml", 3000, 700, 50, "schedule.0.every=2"
    ),
    "odneat-collection": short("scenarios/odneat-collection.toml", 1500, 400),
    "odneat-navigation": short("scenarios/odneat-navigation.toml", 1500, 400),
    "example-plugin": short(
        "examples/swarmkit-example-plugin/scenario.toml", 3000, 700
    ),
}


def env_for(name: str) -> dict:
    env = dict(os.environ)
    if name == "example-plugin":  # its components come from the entry point
        env.pop("SWARMKIT_DISABLE_PLUGIN_AUTOLOAD", None)
    return env


def child(name, out, *extra, timeout=300, env=None):
    scenario, _, sets = SHORT[name]
    args = [*CHILD, str(scenario), str(out)]
    for s in sets:
        args += ["--set", s]
    args += [str(x) for x in extra]
    return subprocess.run(
        args,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env or env_for(name),
        preexec_fn=default_signals,
    )


def assert_same_datasets(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        nan = x.dtype.kind == "f"
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=nan), key


_REFERENCES: dict[tuple, dict] = {}


def reference(name, seed, tmp_path_factory) -> dict:
    """The datasets of the run never interrupted (computed once per seed)."""
    if (name, seed) not in _REFERENCES:
        out = tmp_path_factory.mktemp(f"ref-{name}") / "run.h5"
        done = child(name, out, "--set", f"scenario.seed={seed}")
        assert done.returncode == 0, done.stderr
        _REFERENCES[name, seed] = datasets(out)
    return _REFERENCES[name, seed]


def cli(*args, timeout=300, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "swarmkit.cli", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=default_signals,
        **kw,
    )
