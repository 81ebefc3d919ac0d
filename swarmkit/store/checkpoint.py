"""Checkpoints: the whole simulation state, in a run-file copy, as plain data.

A checkpoint file (`NAME.h5.ckpt`) is the working run file as it was at the
end of a step, plus a `/checkpoint` group holding the state of the engine
and of every component (`Run.checkpoint_state()`). It is written beside the run as a
temporary file and renamed into place, so the previous checkpoint stays
whole until the new one is. Resuming copies it back to the working file
(dropping `/checkpoint`) and restores the state into a freshly set-up run.

State trees (`swarmkit.state`) are stored without pickle, all in one
group: a `tree` dataset (UTF-8 JSON) with the engine's and every
component's tree by role, and the arrays packed into one buffer per dtype
(`.buffer.<dtype>`) that the JSON points into. Decoding
accepts only numbers, text, containers and known bit generators, and checks
every reference, so a crafted checkpoint can fail to load but never runs
code.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
from typing import Any

import attrs
import h5py
import numpy as np

from ..errors import RunFileError
from ..state import ARRAY_KINDS, StatefulState
from .layout import RunFiles
from .safety import abandon, copy_bytes, ensure_space, replace_atomically

CHECKPOINT_FORMAT = 1
_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937")
_MAX_TREE_BYTES = 512 * 2**20


@attrs.frozen
class Checkpoint:
    """A checkpoint read back: where, at which step, with what software."""

    path: Any
    step: int
    created: str
    software: str  # "swarmkit X; plugin Y; ..." that wrote it
    state: dict = attrs.field(repr=False)  # {"engine": tree, "components": {...}}
    lengths: dict = attrs.field(repr=False)  # dataset path -> rows at the step


# -- encoding -------------------------------------------------------------------


class _Encoder:
    def __init__(self):
        self.buffers: dict[str, list[np.ndarray]] = {}
        self.sizes: dict[str, int] = {}

    def array(self, a: np.ndarray) -> dict:
        a = np.asarray(a, order="C")  # (ascontiguousarray makes 0-d arrays 1-d)
        key = a.dtype.newbyteorder("=").str.lstrip("<>|=")
        offset = self.sizes.get(key, 0)
        self.buffers.setdefault(key, []).append(a.ravel())
        self.sizes[key] = offset + a.size
        return {"$a": [key, offset, list(a.shape)]}

    def value(self, v: Any) -> Any:
        if v is None or isinstance(v, bool | str):
            return v
        if isinstance(v, int | float) and not isinstance(v, np.generic):
            return v
        if isinstance(v, np.generic):
            return {"$s": v.dtype.str.lstrip("<>|="), "v": v.item()}
        if isinstance(v, np.ndarray):
            return self.array(v)
        if isinstance(v, np.random.Generator):
            return {"$rng": self.value(v.bit_generator.state)}
        if isinstance(v, StatefulState):
            return {"$o": self.value(v.tree)}
        if isinstance(v, tuple):
            return {"$t": [self.value(x) for x in v]}
        if isinstance(v, list):
            return [self.value(x) for x in v]
        if isinstance(v, dict):
            if all(isinstance(k, str) and not k.startswith("$") for k in v):
                return {k: self.value(x) for k, x in v.items()}
            return {"$d": [[k, self.value(x)] for k, x in v.items()]}
        raise TypeError(f"not a state value: {type(v).__name__}")


def write_tree(group: h5py.Group, tree: dict, keep: list | None = None) -> None:
    """Store a state tree in `group`: its JSON and one buffer per dtype.

    :param keep: a list that receives every object created (the caller
        keeps them open until the file is flushed; see `_writing`).
    """
    keep = [] if keep is None else keep
    enc = _Encoder()
    body = {str(name): enc.value(value) for name, value in tree.items()}
    for key, parts in enc.buffers.items():
        keep.append(_dataset(group, f".buffer.{key}", np.concatenate(parts)))
    text = json.dumps(body, allow_nan=True, separators=(",", ":")).encode()
    keep.append(_dataset(group, "tree", np.frombuffer(text, np.uint8)))


def _dataset(group, name, data):
    kwargs = {}
    if data.size > 1024:
        kwargs = {"compression": "gzip", "compression_opts": 1, "shuffle": True}
    return group.create_dataset(name, data=data, **kwargs)


def tree_bytes(tree: Any) -> int:
    """An upper bound of the bytes a tree's arrays take (for space checks)."""
    if isinstance(tree, np.ndarray):
        return int(tree.nbytes)
    if isinstance(tree, list | tuple):
        return sum(tree_bytes(v) for v in tree) + 8 * len(tree)
    if isinstance(tree, dict):
        return sum(tree_bytes(v) for v in tree.values()) + 16 * len(tree)
    if isinstance(tree, StatefulState):
        return tree_bytes(tree.tree)
    return 16


# -- decoding -------------------------------------------------------------------


class _Decoder:
    def __init__(self, group: h5py.Group, where: str):
        self.group = group
        self.where = where
        self._buffers: dict[str, np.ndarray] = {}

    def fail(self, what: str):
        raise RunFileError(f"{self.where}: {what}; the checkpoint is damaged.")

    def buffer(self, key: str) -> np.ndarray:
        if key not in self._buffers:
            name = f".buffer.{key}"
            if not _allowed_dtype(key) or name not in self.group:
                self.fail(f"no array buffer of dtype {key!r}")
            ds = self.group[name]
            if ds.ndim != 1 or ds.dtype != np.dtype(key):
                self.fail(f"buffer {name} has the wrong shape or dtype")
            self._buffers[key] = ds[()]
        return self._buffers[key]

    def value(self, v: Any) -> Any:
        if v is None or isinstance(v, bool | int | float | str):
            return v
        if isinstance(v, list):
            return [self.value(x) for x in v]
        if not isinstance(v, dict):
            self.fail(f"unexpected JSON value of type {type(v).__name__}")
        marker = next((k for k in v if k.startswith("$")), None)
        if marker is None:
            return {k: self.value(x) for k, x in v.items()}
        if len(v) != (2 if marker == "$s" else 1):
            self.fail(f"malformed {marker} entry")
        if marker == "$a":
            return self.array(v["$a"])
        if marker == "$s":
            dtype = v["$s"]
            if not isinstance(dtype, str) or not _allowed_dtype(dtype):
                self.fail(f"scalar of unsupported dtype {dtype!r}")
            try:
                return np.dtype(dtype).type(v["v"])
            except (KeyError, TypeError, ValueError, OverflowError):
                self.fail("malformed scalar")
        if marker == "$t":
            return tuple(self.value(x) for x in self._list(v["$t"]))
        if marker == "$d":
            out = {}
            for pair in self._list(v["$d"]):
                if not isinstance(pair, list) or len(pair) != 2:
                    self.fail("malformed dict entry")
                key = pair[0]
                if isinstance(key, bool) or not isinstance(key, int | str):
                    self.fail("dict key that is not a string or an integer")
                out[key] = self.value(pair[1])
            return out
        if marker == "$rng":
            return self.generator(self.value(v["$rng"]))
        if marker == "$o":
            return StatefulState(self.value(v["$o"]))
        self.fail(f"unknown entry {marker!r}")

    def _list(self, v) -> list:
        if not isinstance(v, list):
            self.fail("expected a list")
        return v

    def array(self, ref) -> np.ndarray:
        if (
            not isinstance(ref, list)
            or len(ref) != 3
            or not isinstance(ref[0], str)
            or isinstance(ref[1], bool)
            or not isinstance(ref[1], int)
            or not isinstance(ref[2], list)
            or not all(isinstance(n, int) and n >= 0 for n in ref[2])
        ):
            self.fail("malformed array reference")
        key, offset, shape = ref
        buf = self.buffer(key)
        size = int(np.prod(shape, dtype=object))
        if offset < 0 or offset + size > len(buf):
            self.fail("an array reference points outside its buffer")
        return buf[offset : offset + size].reshape(shape).copy()

    def generator(self, state) -> np.random.Generator:
        name = state.get("bit_generator") if isinstance(state, dict) else None
        if name not in _BIT_GENERATORS:
            self.fail(f"unknown bit generator {name!r}")
        bitgen = getattr(np.random, name)()
        try:
            bitgen.state = state
        except (TypeError, ValueError, KeyError, OverflowError):
            self.fail(f"malformed {name} state")
        return np.random.Generator(bitgen)


def _allowed_dtype(text: str) -> bool:
    try:
        dtype = np.dtype(text)
    except TypeError:
        return False
    return dtype.kind in ARRAY_KINDS and dtype.itemsize <= 8


def read_tree(group: h5py.Group, where: str) -> dict:
    """Read back a tree written by `write_tree` (validating every reference)."""
    dec = _Decoder(group, where)
    if "tree" not in group or not isinstance(group["tree"], h5py.Dataset):
        dec.fail("a state group without its tree")
    ds = group["tree"]
    if ds.dtype != np.uint8 or ds.ndim != 1 or ds.shape[0] > _MAX_TREE_BYTES:
        dec.fail("a malformed state tree")
    try:
        body = json.loads(ds[()].tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        dec.fail("a state tree that is not JSON")
    if not isinstance(body, dict):
        dec.fail("a state tree that is not a table")
    return {str(k): dec.value(v) for k, v in body.items()}


# -- the checkpoint file --------------------------------------------------------


def write_checkpoint(
    files: RunFiles, part: h5py.File, run, lengths: dict, pending: dict | None = None
) -> None:
    """Copy the flushed working file and add the run's state; replace atomically.

    :param part: the open working file, flushed.
    :param lengths: dataset path -> rows written (checked when resuming).
    :param pending: dataset path -> rows not yet in the working file, which
        the copy gets (appended series the writer writes in whole chunks).
    """
    pending = pending or {}
    state = run.checkpoint_state()
    size = files.part.stat().st_size
    need = size + tree_bytes(state) + sum(a.nbytes for a in pending.values())
    ensure_space(files.checkpoint_tmp, need, "the checkpoint", need)
    tmp = files.checkpoint_tmp
    try:
        copy_bytes(files.part, tmp)
        with _writing(tmp) as (f, keep):
            lengths = dict(lengths)
            for key, rows in pending.items():
                ds = f[key]
                n = ds.shape[0]
                ds.resize(n + len(rows), axis=0)
                ds[n:] = rows
                lengths[key] = n + len(rows)
            group = f.create_group("checkpoint")
            keep.append(group)
            group.attrs.update(
                format=CHECKPOINT_FORMAT,
                step=int(run.step),
                created=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
                software=software_versions(run.pm),
            )
            tree_group = group.create_group("state")
            keep.append(tree_group)
            rows = {k: int(n) for k, n in lengths.items()}
            write_tree(tree_group, {**state, "lengths": rows}, keep)
        replace_atomically(tmp, files.checkpoint)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def _writing(path):
    """An HDF5 file opened for writing that, if a write fails, is abandoned
    rather than closed (closing a file after a failed write can crash)."""
    f = h5py.File(path, "a")
    keep: list = []  # objects stay open until the flush: closing one writes
    try:
        yield f, keep
        f.flush()  # fails cleanly where a failing close could crash
    except BaseException:
        abandon(f)
        raise
    keep.clear()
    f.close()


def software_versions(pm) -> str:
    """'swarmkit 0.1.0; swarmkit-example-plugin 0.1.0': the software of a
    plugin manager's plugins (a checkpoint resumes only under the same)."""
    from .. import __version__

    dists = getattr(pm, "swarmkit_distributions", {})
    others = sorted({d for d in dists.values() if not d.startswith("swarmkit ")})
    return "; ".join([f"swarmkit {__version__}", *others])


def read_checkpoint(path) -> Checkpoint:
    """Read and validate a checkpoint file; raise RunFileError if it is damaged."""
    where = str(path)
    try:
        with h5py.File(path, "r", locking=False) as f:
            group = f.get("checkpoint")
            if not isinstance(group, h5py.Group):
                raise RunFileError(f"{where}: holds no checkpoint.")
            attrs_ = dict(group.attrs)
            fmt = attrs_.get("format")
            if not isinstance(fmt, int | np.integer) or int(fmt) != CHECKPOINT_FORMAT:
                raise RunFileError(
                    f"{where}: checkpoint format {fmt!r} is not one this swarmkit "
                    f"reads ({CHECKPOINT_FORMAT})."
                )
            step = attrs_.get("step")
            if not isinstance(step, int | np.integer) or int(step) < 0:
                raise RunFileError(f"{where}: the checkpoint has no valid step.")
            if not isinstance(group.get("state"), h5py.Group):
                raise RunFileError(f"{where}: the checkpoint lacks /checkpoint/state.")
            state = read_tree(group["state"], f"{where}: /checkpoint/state")
            lengths = state.get("lengths")
            if not isinstance(lengths, dict) or not all(
                isinstance(n, int) and not isinstance(n, bool) and n >= 0
                for n in lengths.values()
            ):
                raise RunFileError(f"{where}: the checkpoint's lengths are damaged.")
            engine, components = state.get("engine"), state.get("components")
            if not isinstance(engine, dict) or not isinstance(components, dict):
                raise RunFileError(
                    f"{where}: /checkpoint/state lacks the engine or the "
                    f"components; the checkpoint is damaged."
                )
            for role, tree in components.items():
                if not isinstance(tree, dict):
                    raise RunFileError(f"{where}: a bad component state {role}.")
            return Checkpoint(
                path,
                int(step),
                _text(attrs_.get("created", "")),
                _text(attrs_.get("software", "")),
                {"engine": engine, "components": components},
                lengths,
            )
    except RunFileError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise RunFileError(f"{where}: the checkpoint cannot be read ({exc}).") from None


def checkpoint_step(path) -> int | None:
    """The step a checkpoint file holds, reading only its attributes (None if
    there is no readable checkpoint)."""
    try:
        with h5py.File(path, "r", locking=False) as f:
            step = f["checkpoint"].attrs["step"]
        return int(step) if isinstance(step, int | np.integer) else None
    except (OSError, KeyError, ValueError, TypeError, RuntimeError):
        return None


def _text(v) -> str:
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


def rebuild_part(files: RunFiles, checkpoint: Checkpoint) -> None:
    """Make the working file the checkpoint's copy, without `/checkpoint`.

    The rows each dataset had at the checkpoint are checked, so a working
    file can never resume from data that does not match its state.
    """
    tmp = files.part_tmp
    try:
        copy_bytes(files.checkpoint, tmp)
        with _writing(tmp) as (f, keep):
            del f["checkpoint"]
            for key, n in checkpoint.lengths.items():
                ds = f.get(key)
                keep.append(ds)
                if not isinstance(ds, h5py.Dataset) or ds.shape[0] != n:
                    raise RunFileError(
                        f"{files.checkpoint}: {key} does not have the {n} rows the "
                        f"checkpoint recorded; the checkpoint is damaged."
                    )
        replace_atomically(tmp, files.part)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
