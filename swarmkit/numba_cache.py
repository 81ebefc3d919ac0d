"""numba's on-disk cache kept true to the sources it was compiled from.

numba checks a cached function against the file that defines it and no
other, so a ``cache=True`` function that calls one defined in another file
(the built-in item collection calls `swarmkit.geometry.remove_items`) keeps
machine code compiled from that file's old text after it is edited: in an
editable install, a ``git pull`` that changes only `swarmkit.geometry` would
leave the collection running the old geometry. So every folder whose
modules swarmkit loads (its own, and each plugin module's) has its cache
stamped with a digest of the sources its compiled code may depend on:
swarmkit's modules that define compiled functions and the folder's own.
When the digest differs, the folder's cache index files are removed
before any of its functions runs, and numba compiles them again (as
after an upgrade).
The composed steps (`swarmkit.kernels`), which link in the code of what
they call, are named by a hash of the same sources.

Only the folders numba writes a module's cache to are looked at: the
module's ``__pycache__``, or ``NUMBA_CACHE_DIR`` when that is set. A
folder that cannot be written is left as it is; a package installed there
has not been edited in place.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import os
import re
import tempfile
from pathlib import Path

#: the stamp file in a cache folder: the digest its index files match
STAMP = "swarmkit-sources.sha256"
#: the folders refreshed in this process (a run builds a plugin manager,
#: and every entry point of a folder would hash its sources again)
_REFRESHED: set[Path] = set()
#: what marks a module that defines compiled functions (an edit elsewhere,
#: to Python code only, cannot leave compiled code stale)
COMPILED = re.compile(rb"njit|@intrinsic|@overload|register_jitable|\bjit\(")


def compiled_sources(folder: Path) -> list[Path]:
    """The folder's modules that define compiled functions, in name order."""
    found = []
    for path in sorted(folder.glob("*.py")):
        with contextlib.suppress(OSError):
            if COMPILED.search(path.read_bytes()):
                found.append(path)
    return found


@functools.cache
def core_sources() -> tuple[Path, ...]:
    """swarmkit's modules that define compiled functions."""
    root = Path(__file__).parent
    folders = [root, *(p for p in sorted(root.iterdir()) if p.is_dir())]
    return tuple(p for folder in folders for p in compiled_sources(folder))


def digest(folder: Path) -> str:
    """What a folder's compiled code may depend on: swarmkit's modules
    with compiled functions and the folder's own, as one hex digest."""
    h = hashlib.sha256()
    paths = dict.fromkeys([*core_sources(), *compiled_sources(folder)])
    for path in paths:
        h.update(str(path).encode())
        with contextlib.suppress(OSError):
            h.update(path.read_bytes())
    return h.hexdigest()


def cache_folder(folder: Path) -> Path:
    """Where numba keeps the cache of the modules in `folder`."""
    base = os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        return folder / "__pycache__"
    # numba's own naming: the folder's name and a hash of its full path
    path = str(folder.resolve())
    return Path(base) / f"{Path(path).name}_{hashlib.sha1(path.encode()).hexdigest()}"


def refresh(folder: str | Path) -> bool:
    """Remove the cache index files of `folder`'s modules if they may
    have been compiled from other sources than those on disk now, and
    stamp the cache with the current digest, once per process and folder.
    Returns whether any were removed. Never raises for a folder it cannot
    read or write."""
    folder = Path(folder)
    if not folder.is_dir():
        return False
    key = folder.resolve()
    if key in _REFRESHED:  # once per process: what numba loaded stays loaded
        return False
    _REFRESHED.add(key)
    cache = cache_folder(folder)
    stamp, current = cache / STAMP, digest(folder)
    if not cache.is_dir():  # nothing compiled yet: what will be is current
        with contextlib.suppress(OSError):
            cache.mkdir(parents=True)
            _write_stamp(stamp, current)
        return False
    with contextlib.suppress(OSError):
        if stamp.read_text() == current:
            return False
    removed = False
    for index in cache.glob("*.nbi"):
        with contextlib.suppress(OSError):
            index.unlink()
            removed = True
    _write_stamp(stamp, current)
    return removed


def _write_stamp(stamp: Path, text: str) -> None:
    # whole then renamed: two processes may start at once
    with contextlib.suppress(OSError):
        fd, tmp = tempfile.mkstemp(dir=stamp.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, stamp)


def refresh_module(name: str) -> bool:
    """`refresh` for the folder of the module `name`, found without
    importing it (its package is imported), so that nothing it compiles
    at import comes from a stale cache. False, and nothing done, for a
    module that cannot be found or has no file: importing it then says
    why."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return False
    if spec is None or not spec.origin or not spec.has_location:
        return False
    return refresh(Path(spec.origin).parent)


def refresh_core() -> None:
    """`refresh` for swarmkit's own folders with compiled functions."""
    for folder in dict.fromkeys(p.parent for p in core_sources()):
        refresh(folder)


# swarmkit's own modules compile (geometry at import): refreshed before
# any of them is imported (`swarmkit/__init__.py` imports this first)
refresh_core()
