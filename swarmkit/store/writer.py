"""The run writer: an observer that appends a run to its HDF5 working file.

It writes `NAME.h5.part` as the run goes (buffers appended, the file
flushed at least every `flush_seconds` with a heartbeat), writes a
checkpoint file at every `swarmkit_checkpoint`, and renames the working
file to `NAME.h5` when the run completes (see `layout.RunFiles`). Before
every write it checks the write fits, so a full disk stops the run while
the file is still whole (`safety`).
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import os
import socket
import time
from pathlib import Path

import h5py
import numpy as np
import tomli_w

from ..plugins import hookimpl
from . import checkpoint as ckpt
from .layout import CHUNK_ROWS, FORMAT_VERSION, MEANINGS, TABLES, RunFiles
from .output import RunOutput
from .safety import DiskFullError, abandon, ensure_space, fsync_path, resource_problem


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


class RunWriter:
    """Observer that writes a run to its HDF5 files as the run goes.

    :param path: the run's final file (`NAME.h5`); the run is written to
        `NAME.h5.part` and renamed when it completes.
    :param lock: the run's `swarmkit.locks.FileLock`, refreshed with a
        heartbeat at every flush (optional).
    """

    #: it records what each births and evaluations event carries and reads
    #: nothing else of the run then: fused steps may emit those events after
    #: their call (`Run.defer_events`)
    accepts_deferred_events = True
    #: and reads each row's step from the records (`Births.steps`): one
    #: event per fused call does (`Run.batch_events`)
    accepts_event_batches = True
    #: it reads robots from events, which carry robot ids, and the final
    #: genomes in robot-id order (`swarmkit.renumbering`)
    follows_robot_ids = True

    def __init__(self, path: str | Path, flush_seconds: float = 2.0, *, lock=None):
        self.files = RunFiles.of(path)
        self.path = self.files.final
        self.flush_seconds = flush_seconds
        self.lock = lock
        self.file: h5py.File | None = None
        # every object of the file stays open while the file is: HDF5 writes
        # when an object closes, and after a failed write that can crash
        self._open: dict[str, object] = {}
        self.broken: BaseException | None = None  # a write failed: file abandoned
        #: observers' own datasets (`run.output`), written with every flush
        self.output = RunOutput()
        self._buf = {name: {c: [] for c in cols} for name, cols in TABLES.items()}
        self._edges: list[tuple[int, int]] = []
        self._genomes: list[np.ndarray] = []
        self._samples: dict[str, list[float]] = {}
        self._meanings = dict(ENGINE_MEASURES)
        self._last_flush = time.monotonic()

    # -- events ---------------------------------------------------------------
    @hookimpl(tryfirst=True)  # before the observers that write through it
    def swarmkit_run_start(self, run):
        run.output = self.output
        self._meanings = dict(ENGINE_MEASURES)
        for component in getattr(run, "components", {}).values():
            self._meanings.update(getattr(component, "measure_meanings", {}))
        resumed = getattr(run, "resumed_from", None)
        self._guarded(self._open_resumed if resumed is not None else self._create, run)

    def _create(self, run) -> None:
        from .. import __version__

        self.files.final.parent.mkdir(parents=True, exist_ok=True)
        ensure_space(self.files.part, 2**16, "the run file", 2**16)
        f = h5py.File(self.files.part, "w")
        self.file = f
        f.attrs.update(
            format_version=FORMAT_VERSION,
            software="swarmkit",
            swarmkit_version=__version__,
            scenario_name=run.scenario.meta.name,
            seed=run.seed,
            robots=run.n_robots,
            steps=run.steps,
            steps_done=0,
            status="running",
            error="",
            created=_now(),
            finished="",
            wall_time_s=0.0,
        )
        self._identify(f)
        f.create_dataset("scenario", data=run.scenario.to_toml())
        _describe(f["scenario"], "resolved scenario (TOML), defaults filled in", "")
        for name, cols in TABLES.items():
            group = f.create_group(name)
            for col, dtype in cols.items():
                _appendable(group, col, dtype)
        _appendable(f["lineage"], "edges", np.int64, width=2)
        g = f.create_group("genomes")
        try:  # labels for network drawings (a failed set-up may have none)
            inputs, outputs = run.io_labels()
            g.attrs["input_labels"] = json.dumps(inputs)
            g.attrs["output_labels"] = json.dumps(outputs)
        except Exception:  # noqa: BLE001 - labels are a nicety, never a failure
            pass
        _appendable(g, "values", np.float64)
        _appendable(g, "offsets", np.int64)
        _append(g["offsets"], np.zeros(1, np.int64))
        s = f.create_group("samples")
        _appendable(s, "step", np.int64)
        _describe(s["step"], *ENGINE_MEASURES["step"])
        s.attrs["sample_every"] = run.sample_every
        f.create_group("summary")
        for key, (meaning, unit) in MEANINGS.items():
            f[key].attrs["meaning"] = meaning
            f[key].attrs["unit"] = unit
        self._flush(run)

    def _open_resumed(self, run) -> None:
        f = h5py.File(self.files.part, "a")
        self.file = f
        previous = np.atleast_1d(np.asarray(f.attrs.get("resumed_from", []), np.int64))
        f.attrs.update(
            status="running",
            error="",
            finished="",
            resumed_from=np.append(previous, int(run.resumed_from)),
        )
        self._identify(f)
        self._flush(run)

    def _identify(self, f) -> None:
        f.attrs.update(host=socket.gethostname(), pid=os.getpid(), heartbeat=_now())

    @hookimpl
    def swarmkit_births(self, run, births):
        b = self._buf["lineage"]
        b["genome"].append(births.ids)
        b["robot"].append(births.robots)
        b["birth_step"].append(
            np.full(len(births.ids), births.step)
            if births.steps is None
            else births.steps
        )
        pf = births.parent_fitness
        b["parent_fitness"].append(
            np.full(len(births.ids), np.nan) if pf is None else np.asarray(pf, float)
        )
        for child, parents in zip(births.ids.tolist(), births.parents, strict=True):
            self._edges.extend((int(p), child) for p in parents)
        # copies: a strategy may rewrite the arrays it reported
        self._genomes.extend(np.array(g, np.float64).ravel() for g in births.genomes)

    @hookimpl
    def swarmkit_evaluations(self, run, evaluations):
        b = self._buf["evaluations"]
        e = evaluations
        b["robot"].append(e.robots)
        b["generation"].append(e.generations)
        b["genome"].append(e.genome_ids)
        b["fitness"].append(e.fitness)
        b["step"].append(np.full(len(e.robots), e.step) if e.steps is None else e.steps)

    @hookimpl
    def swarmkit_schedule(self, run, step, changes):
        b = self._buf["schedule"]
        for key, value in changes.items():
            b["step"].append(np.array([step], np.int64))
            b["key"].append(np.array([key], object))
            b["value"].append(np.array([_toml_value(value)], object))

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        self._samples.setdefault("step", []).append(step)
        for key, value in measures.items():
            self._samples.setdefault(key, []).append(value)
        if time.monotonic() - self._last_flush >= self.flush_seconds:
            self._guarded(lambda r: self._flush(r, whole_chunks=True), run)

    @hookimpl
    def swarmkit_checkpoint(self, run, step):
        self._guarded(self._checkpoint, run)

    def _checkpoint(self, run) -> None:
        # observers' partial chunks go into the checkpoint's copy only, so
        # the working file never holds a partial chunk it will rewrite
        self._flush(run, whole_chunks=True)
        ckpt.write_checkpoint(
            self.files, self.file, run, self._lengths(), self._pending_rows()
        )

    def _pending_rows(self) -> dict[str, np.ndarray]:
        out = {}
        for group in self.output.groups.values():
            for name, series in group.series_by_name.items():
                if series.pending:
                    out[f"{group.path}/{name}"] = np.concatenate(series.pending)
        return out

    @hookimpl(trylast=True)  # after the observers that write through it
    def swarmkit_run_end(self, run, status, error):
        f = self.file
        if f is None:
            return  # never opened, or abandoned after a failed write
        try:
            with contextlib.suppress(DiskFullError):
                self._flush(run)  # no room: the last rows come back on resume
            if status == "complete":
                for key, value in run.task.summary().items():
                    f["summary"].attrs[key] = value
                final = getattr(getattr(run, "strategy", None), "genome_ids", None)
                if final is not None:
                    final = run.world.in_id_order(final)  # robot r in row r
                    ds = f["lineage"].create_dataset(
                        "final", data=np.asarray(final, np.int64)
                    )
                    _describe(ds, "genome carried by each robot when the run ended", "")
            f.attrs.update(status=status, error=error or "", finished=_now())
            f.close()
        except Exception as exc:
            if resource_problem(exc) is None:
                raise
            abandon(f)
            self.broken = exc
            raise
        finally:
            self.file = None
            self._open.clear()
        if status == "complete":
            fsync_path(self.files.part)
            os.replace(self.files.part, self.files.final)
            fsync_path(self.files.final.parent)
            self.files.checkpoint.unlink(missing_ok=True)

    # -- writing ----------------------------------------------------------------
    def _guarded(self, fn, run) -> None:
        """Run a write; a failed HDF5 write abandons the file (never closed)."""
        try:
            fn(run)
        except DiskFullError:
            raise  # refused before writing: the file is whole
        except Exception as exc:
            if self.file is not None and resource_problem(exc) is not None:
                abandon(self.file)
                self.file = None
                self._open.clear()  # abandoned: their ids are kept alive
                self.broken = exc
            raise

    def _pending_bytes(self, size: int) -> int:
        """An upper bound of what the next flush adds to a file of `size`."""
        n = sum(
            np.asarray(c).nbytes
            for cols in self._buf.values()
            for chunks in cols.values()
            for c in chunks
        )
        n += 16 * len(self._edges) + sum(g.nbytes + 8 for g in self._genomes)
        n += 8 * sum(len(v) for v in self._samples.values())
        n += self.output.pending_bytes()
        # every appended dataset may rewrite its last, partial chunk (but not
        # more than the file holds)
        datasets = len(self._samples) + 20
        return n + min(size, datasets * CHUNK_ROWS * 8) + 64 * 1024

    def _flush(self, run=None, whole_chunks: bool = False) -> None:
        """Write everything buffered; `whole_chunks`: observers' series only
        in whole chunks (periodic flushes: see `_flush_output`)."""
        f = self.file
        size = self.files.part.stat().st_size if self.files.part.exists() else 0
        need = self._pending_bytes(size)
        ensure_space(self.files.part, need, "the run file", size + need)
        for name, cols in self._buf.items():
            for col, chunks in cols.items():
                if chunks:
                    _append(self._ds(f"{name}/{col}"), np.concatenate(chunks))
                    chunks.clear()
        if self._edges:
            _append(self._ds("lineage/edges"), np.array(self._edges, np.int64))
            self._edges.clear()
        if self._genomes:
            lengths = np.array([len(g) for g in self._genomes], np.int64)
            offsets = self._ds("genomes/offsets")
            end = offsets[-1]
            _append(self._ds("genomes/values"), np.concatenate(self._genomes))
            _append(offsets, end + np.cumsum(lengths))
            self._genomes.clear()
        if self._samples.get("step"):
            samples = self._ds("samples")
            for key, values in self._samples.items():
                if key not in samples:
                    dtype = np.int64 if key == "step" else np.float64
                    _appendable(samples, key, dtype)
                    meaning, unit = self._meanings.get(
                        key, (f"sampled measure '{key}'", "")
                    )
                    _describe(samples[key], meaning, unit)
                _append(self._ds(f"samples/{key}"), np.asarray(values))
                values.clear()
        self._flush_output(whole_chunks)
        beat = _now()
        f.attrs["heartbeat"] = beat
        if run is not None:
            f.attrs["steps_done"] = run.step
            f.attrs["wall_time_s"] = float(run.wall_time)
        f.flush()
        if self.lock is not None:
            self.lock.update(heartbeat=beat, step=int(run.step) if run else 0)
        self._last_flush = time.monotonic()

    def _flush_output(self, whole_chunks: bool = False) -> None:
        """Write what observers gave `run.output` since the last flush.

        With `whole_chunks`, a series writes only rows that fill its chunks
        and keeps the rest for later: rewriting a compressed, partly filled
        chunk at every periodic flush leaves the old copy as dead space in
        the file. Checkpoints and the end of a run write everything.
        """
        for group in self.output.groups.values():
            if group.path not in self._open:
                self._open[group.path] = self.file.require_group(group.path)
            g = self._open[group.path]
            for key, value in group.attrs.items():
                if g.attrs.get(key, None) is None or not _equal(g.attrs[key], value):
                    g.attrs[key] = value
            for name, (data, meaning, unit) in list(group.fixed.items()):
                if name not in g:  # a resumed run keeps what it wrote
                    ds = g.create_dataset(name, data=data, **_compressed(data.nbytes))
                    _describe(ds, meaning, unit)
                del group.fixed[name]
            for name, series in group.series_by_name.items():
                key = f"{group.path}/{name}"
                ds = self._open.get(key)
                if ds is None:
                    ds = self._series_dataset(g, name, series)
                    self._open[key] = ds
                    series.written = ds.shape[0]
                if series.pending:
                    rows = np.concatenate(series.pending)
                    series.pending.clear()
                    if whole_chunks:
                        keep = (series.written + len(rows)) % ds.chunks[0]
                        if keep:
                            series.pending.append(rows[len(rows) - keep :])
                            rows = rows[: len(rows) - keep]
                    if len(rows):
                        _append(ds, rows)
                        series.written = ds.shape[0]

    @staticmethod
    def _series_dataset(g, name, series):
        if name in g:
            ds = g[name]
            if ds.dtype != series.dtype or ds.shape[1:] != series.shape:
                raise ValueError(
                    f"{series.path} exists with dtype {ds.dtype} and rows of "
                    f"{ds.shape[1:]}; the observer now writes {series.dtype} rows "
                    f"of {series.shape}"
                )
            return ds
        ds = g.create_dataset(
            name,
            shape=(0, *series.shape),
            maxshape=(None, *series.shape),
            dtype=series.dtype,
            chunks=(series.chunk_rows(), *series.shape),
            compression="gzip",
            compression_opts=4,
            shuffle=True,
        )
        _describe(ds, series.meaning, series.unit)
        return ds

    def _ds(self, key: str):
        """The open object at `key` (opened once, kept open with the file)."""
        obj = self._open.get(key)
        if obj is None:
            obj = self._open[key] = self.file[key]
        return obj

    def _lengths(self) -> dict[str, int]:
        out = {}

        def visit(name, obj):
            if (
                isinstance(obj, h5py.Dataset)
                and obj.maxshape
                and obj.maxshape[0] is None
            ):
                out[name] = int(obj.shape[0])

        self.file.visititems(visit)
        return out


def _equal(a, b) -> bool:
    try:
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    except (TypeError, ValueError):
        return False


#: the measures the engine samples itself
ENGINE_MEASURES = {
    "step": ("steps completed at the sample", "steps"),
    "active_robots": ("robots active (evaluating a genome) at the sample", ""),
}


def _describe(ds, meaning: str, unit: str) -> None:
    ds.attrs["meaning"] = meaning
    ds.attrs["unit"] = unit


def _compressed(nbytes: int) -> dict:
    if nbytes < 1024:
        return {}
    return {"compression": "gzip", "compression_opts": 4, "shuffle": True}


def _toml_value(value) -> str:
    return tomli_w.dumps({"v": value})[len("v = ") :].strip()


def _appendable(group, name, dtype, width=None):
    if dtype == "str":
        dtype = h5py.string_dtype()
    shape, maxshape = ((0,), (None,)) if width is None else ((0, width), (None, width))
    chunks = (CHUNK_ROWS,) if width is None else (CHUNK_ROWS, width)
    return group.create_dataset(
        name,
        shape=shape,
        maxshape=maxshape,
        dtype=dtype,
        chunks=chunks,
        compression="gzip",
        compression_opts=4,
    )


def _append(ds, values) -> None:
    values = np.asarray(values)
    n = ds.shape[0]
    ds.resize(n + len(values), axis=0)
    ds[n:] = values
