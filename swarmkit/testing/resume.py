"""`check_resume`: a run stopped part-way and resumed equals one that was not."""

from __future__ import annotations

import copy
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..interrupts import clear_stop, request_stop
from ..plugins import Registry, hookimpl
from ..scenario import load_scenario
from .scenarios import datasets


class _StopAt:
    """Asks the run to stop (like Ctrl-C) at the first sample at or after `step`."""

    #: reads no per-robot arrays (`swarmkit.renumbering`)
    follows_robot_ids = True

    def __init__(self, step: int):
        self.step = step

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        if step >= self.step:
            request_stop()


def check_resume(
    scenario: dict,
    folder,
    registry: Registry | None = None,
    stops: Iterable[float] = (0.3, 0.7),
) -> None:
    """Assert that stopping and resuming a run changes nothing in its file.

    Runs `scenario` once without a stop, then again, stopping at each
    fraction of its steps in `stops` and resuming from the checkpoint the
    stop wrote; every dataset of the two files must be equal. Stops fall
    on samples, so use a `sample_every` well below the run length.
    """
    from ..errors import RunInterrupted
    from ..runner import execute_at

    data = copy.deepcopy(scenario)
    steps = int(data.get("scenario", {}).get("steps", 10_000))
    data.setdefault("scenario", {})["checkpoint_every"] = max(1, steps // 3)
    sc = load_scenario(data, registry=registry)
    folder = Path(folder)
    plain = execute_at(sc, folder / "plain.h5").path
    stopped = folder / "stopped.h5"
    for frac in stops:
        try:
            execute_at(sc, stopped, observers=[_StopAt(int(frac * steps))])
        except RunInterrupted:
            pass
        finally:
            clear_stop()
    result = execute_at(sc, stopped)
    assert result.path.exists(), "the resumed run did not complete"
    assert result.resumed_from is not None, "the run did not resume from a checkpoint"
    a, b = datasets(plain), datasets(result.path)
    assert a.keys() == b.keys(), f"datasets differ: {sorted(set(a) ^ set(b))}"
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        same = x.shape == y.shape and np.array_equal(
            x, y, equal_nan=x.dtype.kind == "f"
        )
        assert same, (
            f"{key} differs after a stop and resume: some component's state is "
            f"missing from its checkpoint_state() (plugin guide, 'Run state'), "
            f"or a component draws random numbers from outside its own generator"
        )
