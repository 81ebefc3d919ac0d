"""numba's on-disk cache follows edits to the files a compiled function
calls into, not only to its own (`swarmkit.numba_cache`)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from swarmkit import numba_cache

CALLEE = """
import numba

@numba.njit(cache=True)
def value():
    return {}
"""
CALLER = """
import numba
from callee import value

@numba.njit(cache=True)
def twice():
    return 2 * value()
"""


def _call(folder: Path, refresh: bool) -> int:
    """`caller.twice()` in a new process, after `refresh` of the folder
    or not; numba caches under the folder's own __pycache__."""
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(folder)!r})
        if {refresh}:
            from swarmkit import numba_cache
            numba_cache.refresh({str(folder)!r})
        import caller
        print(caller.twice())
    """)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                         capture_output=True, text=True)  # fmt: skip
    return int(out.stdout.split()[-1])


def _edit_callee(folder: Path, value: int) -> None:
    path = folder / "callee.py"
    old = path.stat().st_mtime_ns if path.exists() else time.time_ns()
    path.write_text(CALLEE.format(value))
    later = old + 10**9  # a newer stamp whatever the clock's resolution
    os.utime(path, ns=(later, later))


def test_an_edit_to_a_called_file_is_compiled_after_a_refresh(tmp_path):
    (tmp_path / "caller.py").write_text(CALLER)
    _edit_callee(tmp_path, 1)
    assert _call(tmp_path, refresh=True) == 2
    _edit_callee(tmp_path, 5)
    # numba alone keeps the caller's machine code, built from the old callee
    assert _call(tmp_path, refresh=False) == 2
    # the refresh sees the folder's sources changed and drops the index
    assert _call(tmp_path, refresh=True) == 10
    assert (tmp_path / "__pycache__" / numba_cache.STAMP).read_text() == (
        numba_cache.digest(tmp_path)
    )


def test_a_matching_stamp_keeps_the_cache(tmp_path):
    (tmp_path / "caller.py").write_text(CALLER)
    _edit_callee(tmp_path, 3)
    assert _call(tmp_path, refresh=True) == 6
    indexes = sorted((tmp_path / "__pycache__").glob("*.nbi"))
    assert indexes
    assert numba_cache.refresh(tmp_path) is False
    assert sorted((tmp_path / "__pycache__").glob("*.nbi")) == indexes


def test_swarmkit_sources_are_in_every_folders_digest(tmp_path):
    """An edit to swarmkit's compiled modules (what a plugin's kernels
    call, as the item collection calls `geometry.remove_items`) changes
    the digest of a plugin folder that has no compiled code of its own."""
    before = numba_cache.digest(tmp_path)
    core = {p.name for p in numba_cache.core_sources()}
    assert {"geometry.py", "borrowed.py", "draws.py"} <= core
    assert not core & {"runner.py", "scenario.py"}  # Python only
    assert numba_cache.digest(tmp_path) == before
    (tmp_path / "kernel.py").write_text(CALLEE.format(1))
    assert numba_cache.digest(tmp_path) != before


def test_a_missing_folder_or_module_is_left_alone(tmp_path):
    missing = tmp_path / "gone"
    assert numba_cache.refresh(missing) is False
    assert not missing.exists()
    assert numba_cache.refresh_module("no_such_module_anywhere") is False


def test_a_composed_pass_keeps_its_name_as_the_cache_fills(tmp_path, monkeypatch):
    """Steps compose passes, so a kernel may come from a composed module:
    its folder, the cache of every composition, must not be hashed into
    the name (each new composition would rename the next, and every
    process would compile its steps again)."""
    from swarmkit import kernels

    monkeypatch.setenv("SWARMKIT_CACHE_DIR", str(tmp_path))
    source = "import numba\n\n\n@numba.njit\ndef one(i):\n    return i\n"
    names = {"one": kernels._load(source, {}).one}
    before = kernels._fingerprint("pass", names)
    (tmp_path / "fused" / "swarmkit_fused_another.py").write_text(CALLEE.format(7))
    assert kernels._fingerprint("pass", names) == before
