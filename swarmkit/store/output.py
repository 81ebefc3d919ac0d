"""The documented route for observers into the run file: `run.output`.

Any observer — the built-in recorder, or a third party's — writes its own
datasets into one group of the run file, `/plugins/<name>`:

    group = run.output.group("my-plugin")       # in swarmkit_run_start
    group.write("layout", walls, meaning="...")  # once
    frames = group.series("count", np.int64)     # appended as the run goes
    frames.append(np.array([3]))                 # (k, *shape) rows, or one row
    group.attrs["unit"] = "px"                   # attributes of the group

Rows are buffered and written with the run file's own flushes, so they are
in every checkpoint (and a resumed run goes on from the rows the checkpoint
holds), counted in the writer's space checks, and never pickled. `run.output`
is None when the run has no run file (a run built for a test or a
benchmark). `swarmkit.load(path).plugin_data(name)` reads a group back.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from .layout import CHUNK_ROWS

#: group names: they become HDF5 paths
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
#: dtypes a run file holds (no objects, no pickles)
_KINDS = "biuf"
GROUP = "plugins"


def check_name(name: str, what: str) -> str:
    """Refuse names that are not short plain words (they become HDF5 paths)."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(
            f"{what} {name!r} must be 1 to 64 letters, digits, '_', '.' or '-', "
            f"starting with a letter or digit"
        )
    return name


class Series:
    """An appended dataset: rows of a fixed shape and dtype, in step order."""

    def __init__(self, path: str, dtype, shape: tuple[int, ...], meaning, unit):
        self.path = path
        self.dtype = np.dtype(dtype)
        self.shape = tuple(int(n) for n in shape)
        self.meaning, self.unit = meaning, unit
        self.pending: list[np.ndarray] = []
        self.written = 0  # rows already in the file

    def append(self, rows) -> None:
        """Append rows `(k, *shape)`, or one row of `shape`."""
        rows = np.asarray(rows, self.dtype)
        if rows.shape == self.shape:
            rows = rows[None]
        if rows.shape[1:] != self.shape:
            raise ValueError(
                f"{self.path}: rows of shape {self.shape} expected; got "
                f"{rows.shape[1:]}"
            )
        self.pending.append(np.array(rows, copy=True))

    def __len__(self) -> int:
        return self.written + sum(len(r) for r in self.pending)

    def pending_bytes(self) -> int:
        return sum(r.nbytes for r in self.pending)

    def chunk_rows(self) -> int:
        row = max(1, int(np.prod(self.shape, dtype=np.int64)) * self.dtype.itemsize)
        return max(1, min(CHUNK_ROWS, (256 * 1024) // row))


class OutputGroup:
    """One observer's group of the run file, `/plugins/<name>`."""

    def __init__(self, name: str):
        self.name = name
        self.path = f"{GROUP}/{name}"
        self.series_by_name: dict[str, Series] = {}
        self.fixed: dict[str, tuple[np.ndarray, str, str]] = {}
        self.attrs: dict[str, Any] = {}

    def series(self, name: str, dtype, shape=(), *, meaning="", unit="") -> Series:
        """An appended dataset `name` with rows of `shape` (declared once)."""
        check_name(name, "a series name")
        dtype = np.dtype(dtype)
        if dtype.kind not in _KINDS:
            raise ValueError(f"{self.path}/{name}: dtype {dtype} is not numeric")
        if name in self.series_by_name:
            return self.series_by_name[name]
        made = Series(f"{self.path}/{name}", dtype, shape, meaning, unit)
        self.series_by_name[name] = made
        return made

    def write(self, name: str, data, *, meaning="", unit="") -> None:
        """A dataset written once (left as it is when a run resumes)."""
        check_name(name, "a dataset name")
        data = np.asarray(data)
        if data.dtype.kind not in _KINDS:
            raise ValueError(f"{self.path}/{name}: dtype {data.dtype} is not numeric")
        self.fixed[name] = (data, meaning, unit)


class RunOutput:
    """The run file as observers may write to it; see the module docstring."""

    def __init__(self):
        self.groups: dict[str, OutputGroup] = {}

    def group(self, name: str) -> OutputGroup:
        """The group `/plugins/<name>` (made on first use)."""
        check_name(name, "an output group name")
        if name not in self.groups:
            self.groups[name] = OutputGroup(name)
        return self.groups[name]

    def pending_bytes(self) -> int:
        """Bytes buffered and not yet written."""
        total = 0
        for g in self.groups.values():
            total += sum(s.pending_bytes() for s in g.series_by_name.values())
            total += sum(d.nbytes for d, _, _ in g.fixed.values())
        return total
