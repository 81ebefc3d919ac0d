"""Writing files that survive faults: space checks, atomic replacement.

HDF5 is not journaled: a write that fails half-way (a full disk, a file-size
limit) leaves the file unreadable, and closing it afterwards can crash the
process. So the writer checks before every flush and every checkpoint that
the write fits (free space, quota-free, and the process's file-size limit)
and stops cleanly while the file is still whole; should a write fail anyway
(another process filled the disk meanwhile), the broken file is abandoned,
never closed, and the last checkpoint — a separate file replaced atomically —
is what survives.
"""

from __future__ import annotations

import errno
import os
import re
import resource
import shutil
from pathlib import Path

import h5py

from ..errors import SwarmkitError

#: room kept free beyond an estimated write: HDF5 rewrites partial chunks and
#: metadata, and the file must still be closed cleanly after a refusal
MARGIN_BYTES = 2**20

_RESOURCE_ERRNOS = {
    errno.ENOSPC: "the disk is full",
    errno.EFBIG: "the file-size limit was reached",
    errno.EDQUOT: "the disk quota is exceeded",
}


class DiskFullError(SwarmkitError):
    """A write would not fit (no space, quota or file-size limit)."""

    def __init__(self, path, what: str, need: int, available: int, cause: str):
        self.path = path
        self.cause = cause
        super().__init__(
            f"{cause} ({path}: {what} needs about {_mib(need)}, "
            f"{_mib(available)} available)"
        )


def _mib(n: int) -> str:
    return f"{n / 2**20:.1f} MiB"


def file_size_limit() -> float:
    """This process's file-size limit in bytes (inf if none)."""
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return float("inf") if soft == resource.RLIM_INFINITY else float(soft)


def ensure_space(path: Path, need: int, what: str, final_size: int) -> None:
    """Raise DiskFullError unless `need` more bytes fit beside `path`.

    :param need: bytes about to be written.
    :param final_size: the size `path` will have afterwards (checked against
        the file-size limit).
    """
    need = int(need) + MARGIN_BYTES
    try:
        st = os.statvfs(path.parent)
        free = st.f_bavail * st.f_frsize
    except OSError:
        free = None
    if free is not None and need > free:
        raise DiskFullError(path, what, need, free, "the disk is full")
    limit = file_size_limit()
    if final_size + MARGIN_BYTES > limit:
        raise DiskFullError(
            path,
            what,
            final_size + MARGIN_BYTES,
            int(limit),
            "the file-size limit (ulimit -f) would be exceeded",
        )


def resource_problem(exc: BaseException) -> str | None:
    """'the disk is full' (or similar) if `exc` is a resource failure, else None.

    HDF5 reports failed writes as RuntimeError or OSError with the system
    errno in the message ("errno = 28"); MemoryError is memory running out.
    """
    if isinstance(exc, DiskFullError):
        return exc.cause
    if isinstance(exc, MemoryError):
        return "memory ran out"
    code = getattr(exc, "errno", None)
    if code in _RESOURCE_ERRNOS:
        return _RESOURCE_ERRNOS[code]
    if isinstance(exc, OSError | RuntimeError):
        m = re.search(r"errno = (\d+)", str(exc))
        if m and int(m.group(1)) in _RESOURCE_ERRNOS:
            return _RESOURCE_ERRNOS[int(m.group(1))]
        text = str(exc).lower()
        if "no space left" in text:
            return _RESOURCE_ERRNOS[errno.ENOSPC]
        if "file too large" in text:
            return _RESOURCE_ERRNOS[errno.EFBIG]
    return None


def abandon(f: h5py.File) -> None:
    """Give up a file whose writes failed, without closing it.

    Closing (or letting Python collect) an HDF5 file after a failed write
    makes HDF5 flush again and can crash the process; keeping one more
    reference to each of its objects means they are never closed.
    """
    try:
        for oid in h5py.h5f.get_obj_ids(f.id, types=h5py.h5f.OBJ_ALL):
            h5py.h5i.inc_ref(oid)
            _ABANDONED.append(oid)
        h5py.h5i.inc_ref(f.id)
        _ABANDONED.append(f.id)
    except Exception:  # the file is lost anyway; its checkpoint is not
        pass


_ABANDONED: list = []  # ids kept alive until the process exits


def fsync_path(path: Path) -> None:
    """Flush a file (or folder) to disk."""
    flags = os.O_RDONLY | (os.O_DIRECTORY if path.is_dir() else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def replace_atomically(tmp: Path, final: Path) -> None:
    """Rename `tmp` over `final` once its bytes are on disk."""
    fsync_path(tmp)
    os.replace(tmp, final)
    fsync_path(final.parent)


def copy_bytes(src: Path, dst: Path) -> None:
    """Copy a file's bytes (in the kernel where it can)."""
    shutil.copyfile(src, dst)


def write_text_atomically(path: Path, text: str) -> None:
    """Write a small text file by writing a temporary one and renaming it."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
