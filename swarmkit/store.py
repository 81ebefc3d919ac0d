"""The HDF5 run store: one file per run, appended as the run goes.

Layout (format_version 1; documented in docs/hdf5-format.md):

    /                      attrs: format_version, software="swarmkit",
                           swarmkit_version, scenario_name, seed, robots,
                           steps (planned), steps_done, status, error,
                           created, finished, wall_time_s
    /scenario              the resolved scenario, TOML text
    /summary               attrs: the task's end-of-run measures
    /samples/step          (S,) int64, then one (S,) float64 per measure
    /evaluations/{robot, generation, genome, fitness, step}
    /lineage/{genome, robot, birth_step, parent_fitness}   one row per genome
    /lineage/edges         (E, 2) int64 parent id -> child id
    /lineage/final         (N,) int64 genome each robot carried at the end
    /genomes/values        (sum of lengths,) float64, genomes back to back
    /genomes/offsets       (G + 1,) int64; genome row i is values[o[i]:o[i+1]]
    /schedule/{step, key, value}   scheduled changes that fired (value: TOML)

Rows of /genomes follow /lineage/genome. Every dataset is chunked,
compressed and resizable; buffers are appended and the file flushed at
least every `flush_seconds`. Nothing is pickled: opening an untrusted file
never executes code.
"""

from __future__ import annotations

import datetime as dt
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np
import tomli_w

from .errors import RunFileError
from .plugins import hookimpl

FORMAT_VERSION = 1
STATUSES = ("running", "complete", "failed", "interrupted")

_TABLES = {
    "evaluations": {
        "robot": np.int32,
        "generation": np.int32,
        "genome": np.int64,
        "fitness": np.float64,
        "step": np.int64,
    },
    "lineage": {
        "genome": np.int64,
        "robot": np.int32,
        "birth_step": np.int64,
        "parent_fitness": np.float64,
    },
    "schedule": {"step": np.int64, "key": "str", "value": "str"},
}


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


class RunWriter:
    """Observer that writes a run to its HDF5 file as the run goes."""

    def __init__(self, path: str | Path, flush_seconds: float = 2.0):
        self.path = Path(path)
        self.flush_seconds = flush_seconds
        self.file: h5py.File | None = None
        self._buf = {name: {c: [] for c in cols} for name, cols in _TABLES.items()}
        self._edges: list[tuple[int, int]] = []
        self._genomes: list[np.ndarray] = []
        self._samples: dict[str, list[float]] = {}
        self._last_flush = time.monotonic()

    # -- events ---------------------------------------------------------------
    @hookimpl
    def swarmkit_run_start(self, run):
        from . import __version__

        f = h5py.File(self.path, "w")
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
        f.create_dataset("scenario", data=run.scenario.to_toml())
        f["scenario"].attrs["meaning"] = "resolved scenario (TOML), defaults filled in"
        for name, cols in _TABLES.items():
            group = f.create_group(name)
            for col, dtype in cols.items():
                _appendable(group, col, dtype)
        _appendable(f["lineage"], "edges", np.int64, width=2)
        f["lineage/edges"].attrs["meaning"] = "parent genome id -> child genome id"
        g = f.create_group("genomes")
        _appendable(g, "values", np.float64)
        _appendable(g, "offsets", np.int64)
        _append(g["offsets"], np.zeros(1, np.int64))
        s = f.create_group("samples")
        _appendable(s, "step", np.int64)
        s.attrs["sample_every"] = run.sample_every
        f.create_group("summary")
        _describe(f)
        self._flush()

    @hookimpl
    def swarmkit_births(self, run, births):
        b = self._buf["lineage"]
        b["genome"].append(births.ids)
        b["robot"].append(births.robots)
        b["birth_step"].append(np.full(len(births.ids), births.step))
        pf = births.parent_fitness
        b["parent_fitness"].append(
            np.full(len(births.ids), np.nan) if pf is None else np.asarray(pf, float)
        )
        for child, parents in zip(births.ids.tolist(), births.parents, strict=True):
            self._edges.extend((int(p), child) for p in parents)
        self._genomes.extend(np.asarray(g, np.float64).ravel() for g in births.genomes)

    @hookimpl
    def swarmkit_evaluations(self, run, evaluations):
        b = self._buf["evaluations"]
        e = evaluations
        b["robot"].append(e.robots)
        b["generation"].append(e.generations)
        b["genome"].append(e.genome_ids)
        b["fitness"].append(e.fitness)
        b["step"].append(np.full(len(e.robots), e.step))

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
            self._flush(run)

    @hookimpl
    def swarmkit_run_end(self, run, status, error):
        if self.file is None:
            return
        try:
            self._flush(run)
            if status == "complete":
                for key, value in run.task.summary().items():
                    self.file["summary"].attrs[key] = value
            final = getattr(getattr(run, "strategy", None), "genome_ids", None)
            if final is not None:
                ds = self.file["lineage"].create_dataset(
                    "final", data=np.asarray(final, np.int64)
                )
                ds.attrs["meaning"] = "genome carried by each robot when the run ended"
        finally:
            self.file.attrs.update(status=status, error=error or "", finished=_now())
            self.file.close()
            self.file = None

    # -- writing ----------------------------------------------------------------
    def _flush(self, run=None) -> None:
        f = self.file
        for name, cols in self._buf.items():
            for col, chunks in cols.items():
                if chunks:
                    _append(f[name][col], np.concatenate(chunks))
                    chunks.clear()
        if self._edges:
            _append(f["lineage/edges"], np.array(self._edges, np.int64))
            self._edges.clear()
        if self._genomes:
            lengths = np.array([len(g) for g in self._genomes], np.int64)
            end = f["genomes/offsets"][-1]
            _append(f["genomes/values"], np.concatenate(self._genomes))
            _append(f["genomes/offsets"], end + np.cumsum(lengths))
            self._genomes.clear()
        if self._samples.get("step"):
            for key, values in self._samples.items():
                if key not in f["samples"]:
                    dtype = np.int64 if key == "step" else np.float64
                    _appendable(f["samples"], key, dtype)
                _append(f["samples"][key], np.asarray(values))
                values.clear()
        if run is not None:
            f.attrs["steps_done"] = run.step
            f.attrs["wall_time_s"] = float(run.wall_time)
        f.flush()
        self._last_flush = time.monotonic()


def _toml_value(value) -> str:
    return tomli_w.dumps({"v": value})[len("v = ") :].strip()


def _appendable(group, name, dtype, width=None):
    if dtype == "str":
        dtype = h5py.string_dtype()
    shape, maxshape = ((0,), (None,)) if width is None else ((0, width), (None, width))
    chunks = (4096,) if width is None else (4096, width)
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


_MEANINGS = {
    "evaluations/fitness": (
        "task fitness of one evaluation (items, for item-collection)",
        "",
    ),
    "evaluations/step": ("step at which the evaluation ended", "steps"),
    "evaluations/generation": ("0-based generation of that robot", ""),
    "lineage/birth_step": ("step at which the genome was created", "steps"),
    "lineage/robot": ("robot that created the genome", ""),
    "lineage/parent_fitness": (
        "fitness the first parent had when selected (NaN for founders); a FAEA "
        "history is this column along the line of first parents",
        "",
    ),
    "schedule/step": ("steps completed when the change fired", "steps"),
    "schedule/key": ("dotted scenario key that changed", ""),
    "schedule/value": ("its new value, as TOML", ""),
    "genomes/values": ("genomes back to back, row order of lineage/genome", ""),
    "genomes/offsets": ("genome i is values[offsets[i]:offsets[i+1]]", ""),
    "samples/step": ("steps completed at the sample", "steps"),
}


def _describe(f) -> None:
    for key, (meaning, unit) in _MEANINGS.items():
        f[key].attrs["meaning"] = meaning
        f[key].attrs["unit"] = unit


class RunData:
    """Read access to one run file (see `swarmkit.load`).

    Attributes: `path`, `status`, `scenario` (resolved scenario as a dict),
    `attrs` (the root attributes), `swarm_fitness`, `robot_fitness`;
    methods `phylogeny()`, `genome(id)`, `samples()`.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise RunFileError(f"{self.path}: no such run file.")
        if self.path.is_dir():
            hint = (
                " For an experiment folder, use swarmkit report."
                if (self.path / "experiment.toml").exists()
                else ""
            )
            raise RunFileError(f"{self.path}: is a folder, not a run file.{hint}")
        try:
            # no lock: a run file may be read while its run is still writing
            with h5py.File(self.path, "r", locking=False) as f:
                attrs = dict(f.attrs)
                if attrs.get("software") != "swarmkit" or "format_version" not in attrs:
                    raise RunFileError(
                        f"{self.path}: not a swarmkit run file (an HDF5 file without "
                        f"the swarmkit 'format_version' attribute)."
                    )
                if int(attrs["format_version"]) > FORMAT_VERSION:
                    raise RunFileError(
                        f"{self.path}: format_version {attrs['format_version']} is "
                        f"newer than this swarmkit reads ({FORMAT_VERSION}); upgrade "
                        f"swarmkit."
                    )
                text = f["scenario"][()]
                self._eval = {k: f["evaluations"][k][()] for k in f["evaluations"]}
                self._lineage = {k: f["lineage"][k][()] for k in f["lineage"]}
                self._offsets = f["genomes/offsets"][()]
                self.summary = {k: _py(v) for k, v in f["summary"].attrs.items()}
                self._samples = {k: f["samples"][k][()] for k in f["samples"]}
                self._schedule = _read_schedule(f)
        except RunFileError:
            raise
        except (OSError, KeyError, ValueError) as exc:
            raise RunFileError(
                f"{self.path}: cannot be read as a swarmkit run file ({exc}); it "
                f"may be truncated or not an HDF5 file."
            ) from None
        self.attrs = {k: _py(v) for k, v in attrs.items()}
        self.status: str = self.attrs["status"]
        self.scenario_toml = text.decode() if isinstance(text, bytes) else str(text)
        self.scenario: dict = tomllib.loads(self.scenario_toml)

    @property
    def n_robots(self) -> int:
        """Number of robots in the run."""
        return int(self.attrs["robots"])

    @property
    def robot_fitness(self) -> np.ndarray:
        """(generations, robots): fitness of each robot's g-th evaluation, or NaN."""
        e = self._eval
        g = int(e["generation"].max()) + 1 if len(e["generation"]) else 0
        out = np.full((g, self.n_robots), np.nan)
        out[e["generation"], e["robot"]] = e["fitness"]
        return out

    @property
    def swarm_fitness(self) -> np.ndarray:
        """Swarm fitness per generation, thesis eq. 5.1: sum over robots.

        Only generations that every robot completed are included (robots
        are desynchronised, so the last generations are partial). A run
        whose strategy samples its own `swarm_fitness` (odNEAT, eq. 7.4:
        the mean over robots every `sample_every` cycles) returns that
        series instead, one value per sample.
        """
        if self.fitness_is_sampled:
            return self._samples["swarm_fitness"]
        return self._generation_fitness()

    @property
    def fitness_is_sampled(self) -> bool:
        """Whether the swarm fitness is the strategy's sampled series."""
        return "swarm_fitness" in self._samples

    def _generation_fitness(self) -> np.ndarray:
        rf = self.robot_fitness
        complete = ~np.isnan(rf).any(axis=1)
        n = int(np.argmin(complete)) if not complete.all() else len(complete)
        return rf[:n].sum(axis=1)

    @property
    def generations(self) -> int:
        """Number of generations completed by every robot."""
        return len(self._generation_fitness())

    @property
    def genomes_born(self) -> int:
        """Number of genomes in the lineage (founders included)."""
        return len(self._lineage["genome"])

    def schedule(self) -> list[tuple[int, str, object]]:
        """Scheduled changes that fired: (steps completed, key, new value)."""
        return list(self._schedule)

    def samples(self) -> dict[str, np.ndarray]:
        """Every sampled measure by name, with 'step'."""
        return dict(self._samples)

    def genome(self, genome_id: int) -> np.ndarray:
        """The genome with run-unique id `genome_id`, as a NumPy array."""
        rows = np.flatnonzero(self._lineage["genome"] == genome_id)
        if len(rows) == 0:
            raise KeyError(f"{self.path}: no genome with id {genome_id}")
        i = int(rows[0])
        if i + 1 >= len(self._offsets):
            raise KeyError(f"{self.path}: genome {genome_id} was not flushed")
        with h5py.File(self.path, "r", locking=False) as f:
            return f["genomes/values"][self._offsets[i] : self._offsets[i + 1]]

    @property
    def final_genomes(self) -> np.ndarray:
        """Ids of the genomes the robots carried when the run ended.

        Files without /lineage/final (older, or runs that did not end
        cleanly): each robot's last-born genome.
        """
        if "final" in self._lineage:
            return self._lineage["final"]
        lin = self._lineage
        order = np.lexsort((lin["birth_step"], lin["robot"]))
        robots = lin["robot"][order]
        last = np.r_[robots[1:] != robots[:-1], True]
        return lin["genome"][order][last]

    def phylogeny(self):
        """The phylogeny as a `networkx.DiGraph` (edges parent -> child)."""
        from .lineage import build_phylogeny

        return build_phylogeny(self._lineage, self._eval)


def _read_schedule(f) -> list[tuple[int, str, object]]:
    if "schedule" not in f:  # files written before schedules existed
        return []
    g = f["schedule"]
    keys = g["key"].asstr()[()]
    values = g["value"].asstr()[()]
    return [
        (int(s), str(k), tomllib.loads(f"v = {v}")["v"])
        for s, k, v in zip(g["step"][()], keys, values, strict=True)
    ]


def _py(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
