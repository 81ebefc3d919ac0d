"""The HDF5 run store: writing runs, reading them back, checkpoints.

- `layout`: the format version, tables, meanings, and the files of a run;
- `writer`: `RunWriter`, the observer that writes a run as it goes;
- `reader`: `RunData`, the validating reader (untrusted files welcome);
- `checkpoint`: the simulation state in a run-file copy, and resuming;
- `safety`: space checks and atomic replacement.

Nothing is pickled: opening an untrusted file never executes code. The
format is documented in docs/hdf5-format.md.
"""

from __future__ import annotations

from .layout import FORMAT_VERSION, STATUSES, RunFiles
from .reader import RunData
from .writer import RunWriter

__all__ = ["FORMAT_VERSION", "STATUSES", "RunData", "RunFiles", "RunWriter"]
