"""The run file's layout, shared by the writer and the validating reader.

Everything both sides must agree on lives here: the format version, the
statuses, the tables and their column dtypes, the meaning and unit of every
dataset, and the names of the files beside a run file (docs/hdf5-format.md).
"""

from __future__ import annotations

from pathlib import Path

import attrs
import numpy as np

#: 2 added host, pid, heartbeat and resumed_from, and checkpoint files
FORMAT_VERSION = 2
#: statuses written in the file; `stale` is derived by readers (a `running`
#: file whose writer is gone)
STATUSES = ("running", "complete", "failed", "interrupted")

TABLES: dict[str, dict[str, object]] = {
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

#: dataset path -> (meaning, unit)
MEANINGS: dict[str, tuple[str, str]] = {
    "evaluations/robot": ("robot whose evaluation ended", ""),
    "evaluations/genome": ("genome evaluated", ""),
    "evaluations/fitness": (
        "task fitness of one evaluation (items, for item-collection)",
        "",
    ),
    "evaluations/step": ("step at which the evaluation ended", "steps"),
    "evaluations/generation": ("0-based generation of that robot", ""),
    "lineage/genome": ("run-unique genome id, founders first", ""),
    "lineage/birth_step": ("step at which the genome was created", "steps"),
    "lineage/robot": ("robot that created the genome", ""),
    "lineage/parent_fitness": (
        "fitness the first parent had when selected (NaN for founders); a FAEA "
        "history is this column along the line of first parents",
        "",
    ),
    "lineage/edges": ("parent genome id -> child genome id", ""),
    "schedule/step": ("steps completed when the change fired", "steps"),
    "schedule/key": ("dotted scenario key that changed", ""),
    "schedule/value": ("its new value, as TOML", ""),
    "genomes/values": ("genomes back to back, row order of lineage/genome", ""),
    "genomes/offsets": ("genome i is values[offsets[i]:offsets[i+1]]", ""),
    "samples/step": ("steps completed at the sample", "steps"),
}

CHUNK_ROWS = 4096


@attrs.frozen
class RunFiles:
    """The files of one run: the final file and the ones beside it.

    - `final` (`NAME.h5`) exists only once the run is complete: it is the
      working file renamed into place, so a complete file is never replaced
      by an unfinished one.
    - `part` (`NAME.h5.part`) is the working file, appended and flushed as
      the run goes; a run that failed or was interrupted stays here.
    - `checkpoint` (`NAME.h5.ckpt`) is a copy of the working file taken at
      the last checkpoint plus the whole simulation state, replaced
      atomically: whatever happens to the process, it is readable.
    - `lock` (`NAME.h5.lock`) is held by the one process writing the run.
    """

    final: Path

    @classmethod
    def of(cls, path: str | Path) -> RunFiles:
        """The files of the run whose final file is (or will be) `path`."""
        path = Path(path)
        for suffix in (".part", ".ckpt", ".lock"):
            if path.name.endswith(".h5" + suffix):
                return cls(path.with_name(path.name[: -len(suffix)]))
        return cls(path)

    def _beside(self, suffix: str) -> Path:
        return self.final.with_name(self.final.name + suffix)

    @property
    def part(self) -> Path:
        return self._beside(".part")

    @property
    def checkpoint(self) -> Path:
        return self._beside(".ckpt")

    @property
    def checkpoint_tmp(self) -> Path:
        return self._beside(".ckpt.tmp")

    @property
    def part_tmp(self) -> Path:
        return self._beside(".part.tmp")

    @property
    def lock(self) -> Path:
        return self._beside(".lock")

    def existing(self) -> list[Path]:
        """The run's files that exist, freshest first (final, part, checkpoint)."""
        return [p for p in (self.final, self.part, self.checkpoint) if p.exists()]
