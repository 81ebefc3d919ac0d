"""Reading run files, including files nobody should trust.

`RunData(path)` opens a run file read-only and checks everything it reads
before anything else uses it: the root attributes and their types, the
scenario text (UTF-8, TOML, bounded size), every dataset's dtype, shape and
declared size (against what the file really stores, so a tiny file cannot
declare a 2⁴⁰-row dataset), equal column lengths, indices and ids in range,
lineage edges between known genomes and without cycles. Anything wrong is
one `RunFileError` naming the file and the dataset. Nothing is imported,
unpickled or evaluated: a run file is numbers and text.

Given the final path of a run that is not complete (`NAME.h5` missing), it
reads the working file `NAME.h5.part`, or the last checkpoint
`NAME.h5.ckpt` when the working file is unreadable (see `layout.RunFiles`).
"""

from __future__ import annotations

import datetime as dt
import os
import socket
import stat
import tomllib
from pathlib import Path

import h5py
import numpy as np

from ..errors import RunFileError
from .layout import FORMAT_VERSION, STATUSES, RunFiles

MAX_SCENARIO_BYTES = 16 * 2**20
MAX_ROBOTS = 10**8
#: cells of the (generations x robots) fitness table a reader builds
MAX_TABLE_CELLS = 4 * 10**8
#: a writer on another host counts as gone after this long without a heartbeat
STALE_AFTER_S = 600


def check_regular_file(path: Path, what: str = "run file") -> None:
    """Refuse FIFOs, devices and sockets before anything opens them."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise RunFileError(f"{path}: no such {what}.") from None
    except OSError as exc:
        raise RunFileError(f"{path}: cannot be read ({exc.strerror or exc}).") from None
    if stat.S_ISDIR(mode):
        hint = (
            " For an experiment folder, use swarmkit report."
            if (path / "experiment.toml").exists()
            else ""
        )
        raise RunFileError(f"{path}: is a folder, not a {what}.{hint}")
    if not stat.S_ISREG(mode):
        raise RunFileError(
            f"{path}: is not a regular file (a FIFO, device or socket); a {what} "
            f"must be a file."
        )


def candidates(path: Path) -> list[Path]:
    """The files to try for `path`: itself, or for a missing final file the
    run's working file and then its last checkpoint."""
    if path.exists() or path.is_symlink():
        return [path]
    files = RunFiles.of(path)
    if files.final != path:
        return [path]
    return [p for p in (files.part, files.checkpoint) if p.exists()]


class _Checked:
    """Reads datasets of one open file, each checked before use."""

    def __init__(self, f: h5py.File, path: Path):
        self.f = f
        self.path = path
        self.size = max(path.stat().st_size, 1)

    def fail(self, where: str, what: str):
        raise RunFileError(f"{self.path}: {where} {what}")

    def dataset(self, key: str, kinds: str, ndim: int, width: int | None = None):
        obj = self.checked(key, kinds, ndim, width)
        if obj.dtype.kind == "O" or h5py.check_string_dtype(obj.dtype) is not None:
            try:
                return obj.asstr()[()]
            except (UnicodeDecodeError, ValueError) as exc:
                self.fail(key, f"holds text that is not UTF-8 ({exc}).")
        return obj[()]

    def checked(self, key: str, kinds: str, ndim: int, width: int | None = None):
        """The dataset `key`, its dtype, shape and declared size checked."""
        obj = self.f.get(key)
        if not isinstance(obj, h5py.Dataset):
            self.fail(key, "is missing or is not a dataset; the file is damaged.")
        if obj.dtype.kind not in kinds:
            self.fail(key, f"has dtype {obj.dtype}, not the expected kind.")
        if obj.ndim != ndim or (width is not None and obj.shape[1] != width):
            self.fail(key, f"has shape {obj.shape}, not the expected one.")
        stored = obj.id.get_storage_size()
        declared = obj.size * max(obj.dtype.itemsize, 1)
        # gzip cannot shrink data more than ~1000x: a dataset claiming far
        # more than the file stores is crafted or damaged
        if declared > 2048 * max(stored, 1) + 64 * 2**20 or stored > self.size:
            self.fail(
                key,
                f"declares {obj.shape} ({declared / 2**20:.0f} MiB) but the file "
                f"stores {stored} bytes for it; the file is damaged or crafted.",
            )
        return obj

    def column(self, key: str, kind: str):
        kinds = {"int": "iu", "float": "fiu", "str": "OSU"}[kind]
        return self.dataset(key, kinds, 1)


def _attr_int(attrs: dict, key: str, path, lo: int, hi: int, default=None) -> int:
    value = attrs.get(key, default)
    if value is None:
        raise RunFileError(f"{path}: lacks the '{key}' attribute; the file is damaged.")
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise RunFileError(f"{path}: attribute '{key}' is not an integer ({value!r}).")
    if not lo <= int(value) <= hi:
        raise RunFileError(
            f"{path}: attribute '{key}' = {int(value)} is outside {lo}..{hi}."
        )
    return int(value)


def _attr_str(attrs: dict, key: str, path, default=None) -> str:
    value = attrs.get(key, default)
    if value is None:
        raise RunFileError(f"{path}: lacks the '{key}' attribute; the file is damaged.")
    if isinstance(value, bytes):
        try:
            value = value.decode("utf-8")
        except UnicodeDecodeError:
            raise RunFileError(f"{path}: attribute '{key}' is not UTF-8.") from None
    if not isinstance(value, str):
        raise RunFileError(f"{path}: attribute '{key}' is not text ({value!r}).")
    try:
        value.encode("utf-8")  # h5py hands back undecodable bytes as surrogates
    except UnicodeEncodeError:
        raise RunFileError(f"{path}: attribute '{key}' is not UTF-8 text.") from None
    return value


def _attr_float(attrs: dict, key: str, path, default: float) -> float:
    value = attrs.get(key, default)
    if isinstance(value, bool | np.bool_) or not isinstance(
        value, int | float | np.integer | np.floating
    ):
        raise RunFileError(f"{path}: attribute '{key}' is not a number ({value!r}).")
    return float(value)


def read_attrs(raw: dict, path) -> dict:
    """The validated root attributes (with defaults for optional ones)."""
    if _plain(raw.get("software")) != "swarmkit" or "format_version" not in raw:
        raise RunFileError(
            f"{path}: not a swarmkit run file (an HDF5 file without the swarmkit "
            f"'format_version' attribute)."
        )
    version = _attr_int(raw, "format_version", path, 1, 2**31)
    if version > FORMAT_VERSION:
        raise RunFileError(
            f"{path}: format_version {version} is newer than this swarmkit reads "
            f"({FORMAT_VERSION}); upgrade swarmkit."
        )
    out = {k: _plain(v) for k, v in raw.items()}
    status = _attr_str(raw, "status", path)
    if status not in STATUSES:
        raise RunFileError(
            f"{path}: attribute 'status' = {status!r} is not one of "
            f"{', '.join(STATUSES)}."
        )
    steps = _attr_int(raw, "steps", path, 1, 2**62)
    out.update(
        format_version=version,
        status=status,
        robots=_attr_int(raw, "robots", path, 1, MAX_ROBOTS),
        seed=_attr_int(raw, "seed", path, 0, 2**64 - 1),
        steps=steps,
        steps_done=_attr_int(raw, "steps_done", path, 0, steps),
        scenario_name=_attr_str(raw, "scenario_name", path),
        error=_attr_str(raw, "error", path, ""),
        created=_attr_str(raw, "created", path, ""),
        finished=_attr_str(raw, "finished", path, ""),
        swarmkit_version=_attr_str(raw, "swarmkit_version", path, "?"),
        wall_time_s=_attr_float(raw, "wall_time_s", path, 0.0),
        heartbeat=_attr_str(raw, "heartbeat", path, ""),
        host=_attr_str(raw, "host", path, ""),
    )
    if "pid" in raw:
        out["pid"] = _attr_int(raw, "pid", path, 0, 2**31)
    if "resumed_from" in raw:
        resumed = np.atleast_1d(np.asarray(raw["resumed_from"]))
        if resumed.dtype.kind not in "iu" or resumed.ndim != 1:
            raise RunFileError(f"{path}: attribute 'resumed_from' is not integers.")
        out["resumed_from"] = [int(v) for v in resumed]
    return out


def _plain(value):
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _table(c: _Checked, group: str, columns: dict[str, str], optional=()) -> dict:
    if not isinstance(c.f.get(group), h5py.Group):
        c.fail(f"/{group}", "is missing; the file is damaged.")
    out = {}
    for name, kind in columns.items():
        key = f"{group}/{name}"
        if name in optional and key not in c.f:
            continue
        out[name] = c.column(key, kind)
    lengths = {len(v) for v in out.values()}
    if len(lengths) > 1:
        sizes = ", ".join(f"{k} {len(v)}" for k, v in out.items())
        c.fail(f"/{group}", f"has columns of different lengths ({sizes}).")
    return out


def _in_range(c: _Checked, key: str, values: np.ndarray, lo, hi) -> None:
    if len(values) and (values.min() < lo or values.max() > hi):
        c.fail(key, f"holds values outside {lo}..{hi}; the file is damaged.")


def _read_content(c: _Checked, attrs: dict) -> dict:
    robots, steps = attrs["robots"], attrs["steps"]
    ev = _table(
        c,
        "evaluations",
        {
            "robot": "int",
            "generation": "int",
            "genome": "int",
            "fitness": "float",
            "step": "int",
        },
    )
    _in_range(c, "evaluations/robot", ev["robot"], 0, robots - 1)
    _in_range(c, "evaluations/generation", ev["generation"], 0, len(ev["robot"]))
    _in_range(c, "evaluations/step", ev["step"], 0, steps)
    lin = _table(
        c,
        "lineage",
        {
            "genome": "int",
            "robot": "int",
            "birth_step": "int",
            "parent_fitness": "float",
        },
        optional=("parent_fitness",),
    )
    ids = lin["genome"]
    _in_range(c, "lineage/genome", ids, 0, 2**62)
    _in_range(c, "lineage/robot", lin["robot"], 0, robots - 1)
    _in_range(c, "lineage/birth_step", lin["birth_step"], 0, steps)
    if len(np.unique(ids)) != len(ids):
        c.fail("lineage/genome", "holds the same genome id twice.")
    if len(ev["genome"]) and not np.isin(ev["genome"], ids).all():
        c.fail("evaluations/genome", "names genomes that are not in /lineage.")
    edges = c.dataset("lineage/edges", "iu", 2, width=2)
    if len(edges) and not np.isin(edges, ids).all():
        c.fail("lineage/edges", "links genomes that are not in /lineage.")
    _check_acyclic(c, edges)
    lin["edges"] = edges
    if "lineage/final" in c.f:
        final = c.column("lineage/final", "int")
        if len(final) != robots or not np.isin(final, ids).all():
            c.fail("lineage/final", "is not one known genome per robot.")
        lin["final"] = final
    offsets = c.column("genomes/offsets", "int")
    n_values = c.checked("genomes/values", "fiu", 1).shape[0]
    if (
        len(offsets) == 0
        or len(offsets) > len(ids) + 1
        or offsets[0] != 0
        or (np.diff(offsets) < 0).any()
        or offsets[-1] > n_values
    ):
        c.fail("genomes/offsets", "does not index /genomes/values consistently.")
    return {"evaluations": ev, "lineage": lin, "offsets": offsets}


def _check_acyclic(c: _Checked, edges: np.ndarray) -> None:
    if not len(edges):
        return
    if (edges[:, 0] == edges[:, 1]).any():
        c.fail("lineage/edges", "makes a genome its own parent (a lineage cycle).")
    if (edges[:, 0] < edges[:, 1]).all():
        return  # ids grow with birth: parents always precede children
    import networkx as nx

    graph = nx.DiGraph(edges.tolist())
    if not nx.is_directed_acyclic_graph(graph):
        c.fail("lineage/edges", "contains a cycle; a lineage is a tree of births.")


def _read_samples(c: _Checked) -> dict[str, np.ndarray]:
    group = c.f.get("samples")
    if not isinstance(group, h5py.Group):
        c.fail("/samples", "is missing; the file is damaged.")
    out = {}
    for name in group:
        out[name] = c.column(
            f"samples/{name}", "int" if name == "step" else "float"
        ).astype(np.int64 if name == "step" else np.float64, copy=False)
    if "step" not in out:
        c.fail("samples/step", "is missing; the file is damaged.")
    n = len(out["step"])
    for name, values in out.items():
        if len(values) != n:
            c.fail(f"samples/{name}", f"has {len(values)} rows, samples/step {n}.")
    if n and (np.diff(out["step"]) < 0).any():
        c.fail("samples/step", "is not in increasing order.")
    return out


def _read_schedule(c: _Checked) -> list[tuple[int, str, object]]:
    if "schedule" not in c.f:  # files written before schedules existed
        return []
    t = _table(c, "schedule", {"step": "int", "key": "str", "value": "str"})
    out = []
    for s, k, v in zip(t["step"], t["key"], t["value"], strict=True):
        try:
            value = tomllib.loads(f"v = {v}")["v"]
        except (tomllib.TOMLDecodeError, KeyError):
            c.fail("schedule/value", f"holds {v!r}, which is not a TOML value.")
        out.append((int(s), str(k), value))
    return out


def _read_scenario(c: _Checked) -> tuple[str, dict]:
    obj = c.f.get("scenario")
    if not isinstance(obj, h5py.Dataset) or obj.ndim != 0:
        c.fail("/scenario", "is missing or is not a scalar text dataset.")
    if obj.dtype.kind not in "OS" or obj.dtype.itemsize > MAX_SCENARIO_BYTES:
        c.fail("/scenario", "is not text.")
    if obj.id.get_storage_size() > MAX_SCENARIO_BYTES:
        c.fail("/scenario", "is larger than any scenario (16 MiB).")
    raw = obj[()]
    if isinstance(raw, str):
        try:
            raw.encode("utf-8")
        except UnicodeEncodeError:
            c.fail("/scenario", "is not UTF-8 text.")
        text = raw
    elif isinstance(raw, bytes):
        if len(raw) > MAX_SCENARIO_BYTES:
            c.fail("/scenario", "is larger than any scenario (16 MiB).")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            c.fail("/scenario", "is not UTF-8 text.")
    else:
        c.fail("/scenario", "is not text.")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        c.fail("/scenario", f"is not valid TOML ({exc}).")
    for table in ("scenario", "controller", "task", "evolution"):
        if table in data and not isinstance(data[table], dict):
            c.fail("/scenario", f"has a '{table}' that is not a table.")
    return text, data


def _read_summary(c: _Checked) -> dict:
    group = c.f.get("summary")
    if not isinstance(group, h5py.Group):
        return {}
    out = {}
    for key, value in group.attrs.items():
        value = _plain(value)
        if isinstance(value, bool) or not isinstance(value, int | float):
            c.fail(f"/summary attribute '{key}'", "is not a number.")
        out[key] = value
    return out


def peek(path: str | Path) -> tuple[dict, str, Path]:
    """(root attributes with the effective status, scenario TOML, file read)
    of a run file, reading nothing else; falls back like `RunData`."""
    requested = Path(path)
    tries = candidates(requested)
    if not tries:
        check_regular_file(requested)
    first_error = None
    for candidate in tries:
        try:
            check_regular_file(candidate)
            with h5py.File(candidate, "r", locking=False) as f:
                c = _Checked(f, candidate)
                attrs = read_attrs(dict(f.attrs), candidate)
                text, _ = _read_scenario(c)
        except RunFileError as exc:
            first_error = first_error or exc
            continue
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            first_error = first_error or RunFileError(
                f"{candidate}: cannot be read as a swarmkit run file ({exc})."
            )
            continue
        if attrs["status"] == "running" and _writer(candidate, attrs) is None:
            attrs["status"] = "stale"
        return attrs, text, candidate
    raise first_error


def _writer(path: Path, attrs: dict) -> dict | None:
    from ..locks import holder

    info = holder(RunFiles.of(path).lock)
    if info is not None:
        return info
    host = attrs.get("host", "")
    if host and host != socket.gethostname():
        # another machine: flock may not reach it; trust a fresh heartbeat
        age = heartbeat_age(attrs.get("heartbeat", ""))
        if age is not None and age < STALE_AFTER_S:
            return {"host": host, "pid": attrs.get("pid", "?")}
    return None


def heartbeat_age(beat: str) -> float | None:
    """Seconds since an ISO time (None if it is not one)."""
    try:
        t = dt.datetime.fromisoformat(beat or "")
    except ValueError:
        return None
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    return (dt.datetime.now(dt.UTC) - t).total_seconds()


class RunData:
    """Read access to one run file (see `swarmkit.load`), validated on open.

    Attributes: `path` (the file read: `NAME.h5`, or for an unfinished run
    its `.part` or `.ckpt`), `status` (`complete`, `failed`, `interrupted`,
    `running`, or `stale` for a running file whose writer is gone),
    `scenario` (resolved scenario as a dict), `attrs` (the root attributes),
    `swarm_fitness`, `robot_fitness`; methods `phylogeny()`, `genome(id)`,
    `samples()`, `writer()`.
    """

    def __init__(self, path: str | Path):
        requested = Path(path)
        tries = candidates(requested)
        if not tries:
            check_regular_file(requested)  # raises the 'no such file' error
        first_error = None
        for candidate in tries:
            try:
                self._open(candidate)
                break
            except RunFileError as exc:
                first_error = first_error or exc
        else:
            raise first_error
        self.requested = requested

    def _open(self, path: Path) -> None:
        check_regular_file(path)
        self.path = path
        try:
            # no lock: a run file may be read while its run is still writing
            with h5py.File(path, "r", locking=False) as f:
                c = _Checked(f, path)
                attrs = read_attrs(dict(f.attrs), path)
                self.scenario_toml, self.scenario = _read_scenario(c)
                content = _read_content(c, attrs)
                self._samples = _read_samples(c)
                self._schedule = _read_schedule(c)
                self.summary = _read_summary(c)
        except RunFileError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise RunFileError(
                f"{path}: cannot be read as a swarmkit run file ({exc}); it may "
                f"be truncated or not an HDF5 file."
            ) from None
        self._eval = content["evaluations"]
        self._lineage = content["lineage"]
        self._offsets = content["offsets"]
        self.attrs = attrs
        self.written_status: str = attrs["status"]
        self.status: str = self._effective_status()

    # -- who is writing ----------------------------------------------------------
    def _effective_status(self) -> str:
        if self.written_status != "running":
            return self.written_status
        return "running" if self.writer() is not None else "stale"

    def writer(self) -> dict | None:
        """The live process writing this run (host, pid, ...), or None."""
        return _writer(self.path, self.attrs)

    def heartbeat_age(self) -> float | None:
        """Seconds since the writer last flushed (None if unknown)."""
        return heartbeat_age(self.attrs.get("heartbeat", ""))

    # -- contents ---------------------------------------------------------------
    @property
    def n_robots(self) -> int:
        """Number of robots in the run."""
        return int(self.attrs["robots"])

    @property
    def robot_fitness(self) -> np.ndarray:
        """(generations, robots): fitness of each robot's g-th evaluation, or NaN."""
        e = self._eval
        g = int(e["generation"].max()) + 1 if len(e["generation"]) else 0
        if g * self.n_robots > MAX_TABLE_CELLS:
            raise RunFileError(
                f"{self.path}: {g} generations x {self.n_robots} robots is too "
                f"large a fitness table to build ({g * self.n_robots} cells)."
            )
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

    def swarm_fitness_steps(self) -> np.ndarray:
        """The step at which each value of `swarm_fitness` was complete: the
        sample steps of a sampled series, else the step at which the last
        robot ended that generation's evaluation."""
        if self.fitness_is_sampled:
            return self._samples["step"]
        n = len(self._generation_fitness())
        e = self._eval
        ends = np.zeros(n, np.int64)
        inside = e["generation"] < n
        np.maximum.at(ends, e["generation"][inside], e["step"][inside])
        return ends

    def founders(self) -> dict[int, int]:
        """Genome id -> the founder it descends from along first parents
        (the smallest parent id of a crossover child)."""
        lin = self._lineage
        ids = lin["genome"].tolist()
        parent = dict.fromkeys(ids, -1)
        edges = lin.get("edges")
        if edges is not None and len(edges):
            ordered = sorted(edges.tolist(), key=lambda e: (e[1], e[0]), reverse=True)
            for p, c in ordered:
                parent[c] = p  # the smallest parent id is written last and wins
        root: dict[int, int] = {}
        for g in sorted(ids):  # parents have smaller ids: their roots are known
            p = parent.get(g, -1)
            root[g] = g if p < 0 or p not in root else root[p]
        return root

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

    def samples_frame(self):
        """The sampled measures as a tidy pandas DataFrame (step, measure,
        value); needs the pandas extra."""
        from ..frames import samples_frame

        return samples_frame(self)

    def evaluations_frame(self):
        """One row per evaluation (robot, generation, genome, fitness, step)
        as a pandas DataFrame; needs the pandas extra."""
        from ..frames import evaluations_frame

        return evaluations_frame(self)

    def genome(self, genome_id: int) -> np.ndarray:
        """The genome with run-unique id `genome_id`, as a NumPy array."""
        rows = np.flatnonzero(self._lineage["genome"] == genome_id)
        if len(rows) == 0:
            raise KeyError(f"{self.path}: no genome with id {genome_id}")
        i = int(rows[0])
        if i + 1 >= len(self._offsets):
            raise KeyError(f"{self.path}: genome {genome_id} was not flushed")
        try:
            with h5py.File(self.path, "r", locking=False) as f:
                return f["genomes/values"][self._offsets[i] : self._offsets[i + 1]]
        except (OSError, KeyError, ValueError, RuntimeError) as exc:
            raise RunFileError(
                f"{self.path}: genome {genome_id} cannot be read ({exc})."
            ) from None

    def sample_meanings(self) -> dict[str, tuple[str, str]]:
        """Measure name -> (meaning, unit) from /samples' attributes ('' when
        a file does not say)."""
        out = {}
        try:
            with h5py.File(self.path, "r", locking=False) as f:
                for name, ds in f["samples"].items():
                    texts = []
                    for key in ("meaning", "unit"):
                        v = ds.attrs.get(key, "")
                        v = v.decode("utf-8", "replace") if isinstance(v, bytes) else v
                        texts.append(v[:200] if isinstance(v, str) else "")
                    out[name] = (texts[0], texts[1])
        except (OSError, KeyError, ValueError, RuntimeError):
            return {}
        return out

    def io_labels(self) -> tuple[list[str] | None, list[str] | None]:
        """The controller's input and output labels (sensor and actuator
        columns), or None for files written before they were recorded."""
        import json

        out = []
        try:
            with h5py.File(self.path, "r", locking=False) as f:
                attrs = f["genomes"].attrs
                for key in ("input_labels", "output_labels"):
                    raw = attrs.get(key)
                    if isinstance(raw, bytes):
                        raw = raw.decode("utf-8", "replace")
                    labels = json.loads(raw) if isinstance(raw, str) else None
                    ok = isinstance(labels, list) and all(
                        isinstance(x, str) and len(x) < 200 for x in labels
                    )
                    out.append(labels if ok and len(labels) < 100_000 else None)
        except (OSError, KeyError, ValueError, RuntimeError):
            return None, None
        return out[0], out[1]

    def genomes(self, genome_ids) -> list[np.ndarray]:
        """The genomes with these ids (one file read for all of them)."""
        ids = [int(g) for g in np.asarray(genome_ids).ravel()]
        column = self._lineage["genome"].tolist()
        row = {g: i for i, g in reversed(list(enumerate(column)))}  # first wins
        spans = []
        for g in ids:
            i = row.get(g)
            if i is None:
                raise KeyError(f"{self.path}: no genome with id {g}")
            if i + 1 >= len(self._offsets):
                raise KeyError(f"{self.path}: genome {g} was not flushed")
            spans.append((int(self._offsets[i]), int(self._offsets[i + 1])))
        try:
            with h5py.File(self.path, "r", locking=False) as f:
                values = f["genomes/values"]
                return [values[a:b] for a, b in spans]
        except (OSError, KeyError, ValueError, RuntimeError) as exc:
            raise RunFileError(
                f"{self.path}: genomes cannot be read ({exc})."
            ) from None

    @property
    def final_genomes(self) -> list[np.ndarray]:
        """The genomes (value arrays) the robots carried when the run ended,
        in the order of `final_genome_ids`."""
        return self.genomes(self.final_genome_ids)

    @property
    def final_genome_ids(self) -> np.ndarray:
        """Ids of the genomes the robots carried when the run ended.

        Files without /lineage/final (older, or runs that did not end
        cleanly): each robot's last-born genome.
        """
        if "final" in self._lineage:
            return self._lineage["final"]
        lin = self._lineage
        order = np.lexsort((lin["birth_step"], lin["robot"]))
        robots = lin["robot"][order]
        last = np.r_[robots[1:] != robots[:-1], True] if len(robots) else []
        return lin["genome"][order][last]

    def phylogeny(self):
        """The phylogeny as a `networkx.DiGraph` (edges parent -> child)."""
        from ..lineage import build_phylogeny

        return build_phylogeny(self._lineage, self._eval)

    def recording(self):
        """The recorded behaviour, a `swarmkit.store.recording.Recording`
        (frames read on demand); RunFileError if the run has none."""
        from .recording import Recording

        return Recording(self.path)

    def show(self, max_mb: float = 5.0, height: int = 760):
        """The browser viewer of this run, inline in a notebook.

        Returns an object that Jupyter displays (the self-contained export
        in an iframe, frames decimated to `max_mb`); `.save(path)` writes
        it as an HTML file.
        """
        from ..viewer.export import InlineViewer, export_html

        return InlineViewer(export_html(self.path, max_mb), height)

    def plugin_data(self, name: str) -> dict:
        """What an observer wrote through `run.output.group(name)`.

        :return: `{"attrs": {...}, "datasets": {name: array}}`, every
            dataset read into memory (checked like the rest of the file).
        """
        from .output import GROUP, check_name

        try:
            check_name(name, "a plugin group")
        except ValueError as exc:
            raise KeyError(str(exc)) from None
        key = f"{GROUP}/{name}"
        try:
            with h5py.File(self.path, "r", locking=False) as f:
                group = f.get(key)
                if not isinstance(group, h5py.Group):
                    raise KeyError(f"{self.path}: no /{key} group in the run file")
                c = _Checked(f, self.path)
                datasets = {}
                for ds_name, obj in group.items():
                    if isinstance(obj, h5py.Dataset):
                        checked = c.checked(f"{key}/{ds_name}", "biuf", obj.ndim)
                        datasets[ds_name] = checked[()]
                attrs = {k: _plain(v) for k, v in group.attrs.items()}
        except (RunFileError, KeyError):
            raise
        except (OSError, ValueError, TypeError, RuntimeError) as exc:
            raise RunFileError(f"{self.path}: /{key} cannot be read ({exc}).") from None
        return {"attrs": attrs, "datasets": datasets}
