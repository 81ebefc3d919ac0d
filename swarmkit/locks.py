"""One writer per run file and per experiment folder: advisory file locks.

A lock is a small file beside what it protects (`NAME.h5.lock`,
`FOLDER/experiment.lock`) holding who took it (host, pid, time, what for),
locked with `flock`. The kernel releases a `flock` when its process dies,
however it dies, so a lock left by a killed process is simply free: the
next writer takes it over, with no guessing from pids or ages. A second
writer is refused at once with a message naming the holder.

Locks are advisory and local to what the filesystem's `flock` covers (a
local disk, and NFS on Linux); see docs/reliability.md.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import json
import os
import socket
import time
from pathlib import Path

from .errors import SwarmkitError


class LockedError(SwarmkitError):
    """Another live process holds the lock."""


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def describe_holder(info: dict) -> str:
    """'pid 123 on host h since T' from a lock file's contents."""
    if not info:
        return "another process"
    return (
        f"pid {info.get('pid', '?')} on host {info.get('host', '?')} since "
        f"{info.get('since', '?')}"
    )


def _read_info(fd: int) -> dict:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 4096).decode("utf-8", "replace")
        info = json.loads(text) if text.strip() else {}
        return info if isinstance(info, dict) else {}
    except (OSError, ValueError):
        return {}


class FileLock:
    """An exclusive lock on `path`, held by this process until `release()`.

    :param path: the lock file (created if missing).
    :param what: what it protects, for the refusal message ("run file X").
    """

    def __init__(self, path: str | Path, what: str):
        self.path = Path(path)
        self.what = what
        self._fd: int | None = None
        self.previous: dict = {}  # the contents left by a dead holder, if any

    def acquire(self, wait: float = 0.0) -> FileLock:
        """Take the lock or raise LockedError naming the holder.

        :param wait: seconds to keep trying while another process holds it
            (0: refuse at once, after a few quick retries).
        """
        deadline = time.monotonic() + wait
        attempt = 0
        known: dict = {}  # the holder as last read whole (a read can meet a write)
        while True:
            attempt += 1
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                known = _read_info(fd) or known
                holder = describe_holder(known)
                os.close(fd)
                # `holder()` probes hold it for microseconds: retry a little
                if attempt < 5 or time.monotonic() < deadline:
                    time.sleep(0.02)
                    continue
                raise LockedError(
                    f"{self.what} is being written by {holder}; a second writer "
                    f"would destroy its data. Wait for it to finish or stop it, "
                    f"or use another --out folder."
                ) from None
            except OSError as exc:  # e.g. ENOLCK: a filesystem without flock
                os.close(fd)
                if os.environ.get("SWARMKIT_NO_LOCKS"):
                    return self
                raise LockedError(
                    f"{self.what}: its lock {self.path} cannot be taken "
                    f"({exc.strerror or exc}): this filesystem does not support "
                    f"file locks. Write to a local folder, or set "
                    f"SWARMKIT_NO_LOCKS=1 and make sure only one process writes."
                ) from None
            # a holder that released may have unlinked the file between our
            # open and our flock: then we locked an orphan; try again
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                if attempt > 100:
                    raise LockedError(f"{self.what}: cannot take its lock {self.path}.")
                continue
            self.previous = _read_info(fd)
            self._fd = fd
            self.update()
            return self

    def update(self, **extra) -> None:
        """Rewrite the holder information (with `extra` fields, e.g. a heartbeat)."""
        if self._fd is None:
            return
        info = {
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "since": getattr(self, "_since", None) or _now(),
            "what": self.what,
            **extra,
        }
        self._since = info["since"]
        data = json.dumps(info).encode()
        # one write over the old contents, padded with spaces to their
        # length, never a truncation first: a reader always finds whole JSON
        try:
            data += b" " * max(0, os.fstat(self._fd).st_size - len(data))
            os.pwrite(self._fd, data, 0)
        except OSError:
            pass  # the information is a courtesy; the flock is the lock

    def release(self) -> None:
        """Give the lock up and remove its file."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink(missing_ok=True)
        os.close(self._fd)  # closing drops the flock
        self._fd = None

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def __enter__(self) -> FileLock:
        return self if self.held else self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def holder(path: str | Path) -> dict | None:
    """Who holds the lock at `path` (its info dict), or None if nobody does."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read_info(fd) or {"pid": "?", "host": "?"}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)
