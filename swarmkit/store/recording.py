"""Reading a run's recorded behaviour (`/plugins/record`), lazily and checked.

The layout (written by the `recorder` observer, documented in
docs/hdf5-format.md) needs no plugin to read: `Recording(path)` checks the
group's shapes, dtypes and declared sizes when it opens, keeps only the
frame steps in memory, and reads frames on demand — one frame, or a block
of frames for a video or a viewer.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..errors import RunFileError
from .reader import _attr_float, _Checked, candidates, check_regular_file

#: the recorder's group in the run file (under /plugins)
GROUP = "plugins/record"
#: per-robot series: name -> (dtype kinds, trailing shape given N)
_ROBOT_SERIES = {"pose": ("f", 3), "genome": ("iu", None), "fitness": ("f", None)}


class Recording:
    """The recorded frames of one run file.

    Attributes: `path`, `steps` (F,) the step of each frame, `n_robots`,
    `n_items`, `scene` (segments, item_colour, bounds, robot_radius,
    item_radius, item_footprint, item_colours, world, every), `series` (the
    names recorded: pose, genome, fitness, state.<name>, item_pos,
    item_active).
    """

    def __init__(self, path: str | Path):
        requested = Path(path)
        tries = candidates(requested) or [requested]
        self.path = tries[0]
        check_regular_file(self.path)
        try:
            with h5py.File(self.path, "r", locking=False) as f:
                self._read_layout(f)
        except RunFileError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise RunFileError(
                f"{self.path}: its recording cannot be read ({exc})."
            ) from None

    def _read_layout(self, f: h5py.File) -> None:
        group = f.get(GROUP)
        if not isinstance(group, h5py.Group) or "step" not in group:
            raise RunFileError(
                f"{self.path}: this run has no recording (it ran with [record] "
                f"every = 0, or was written by a swarmkit without recordings); "
                f"run it again to record its behaviour."
            )
        c = _Checked(f, self.path)
        steps = c.column(f"{GROUP}/step", "int")
        if len(steps) and (np.diff(steps) <= 0).any():
            c.fail(f"{GROUP}/step", "is not increasing.")
        n_frames = len(steps)
        robots = f.attrs.get("robots")
        if not isinstance(robots, int | np.integer) or robots < 1:
            c.fail("/", "has no valid 'robots' attribute.")
        n = int(robots)
        self.series: list[str] = []
        self._shapes: dict[str, tuple] = {}
        for name in group:
            if name in ("step", "segments", "item_colour"):
                continue
            obj = c.checked(f"{GROUP}/{name}", "biuf", _ndim(name))
            if obj.shape[0] != n_frames:
                c.fail(f"{GROUP}/{name}", f"has {obj.shape[0]} frames, step has "
                       f"{n_frames}.")  # fmt: skip
            self._check_shape(c, name, obj, n)
            self.series.append(name)
            self._shapes[name] = obj.shape
        segments = c.dataset(f"{GROUP}/segments", "fiu", 2, width=4)
        colours = c.column(f"{GROUP}/item_colour", "int")
        m = len(colours)
        for name in ("item_pos", "item_active"):
            if name in self._shapes and self._shapes[name][1] != m:
                c.fail(f"{GROUP}/{name}", f"is not one row per item ({m} items).")
        attrs = dict(group.attrs)
        bounds = np.asarray(attrs.get("bounds", []), float)
        if bounds.shape != (4,) or not np.isfinite(bounds).all():
            c.fail(f"{GROUP} attribute 'bounds'", "is not 4 finite numbers.")
        self.scene = {
            "segments": np.asarray(segments, float),
            "item_colour": colours,
            "bounds": bounds,
            "world": str(attrs.get("world", "")),
            "every": int(attrs.get("every", 0)),
        }
        for key in ("robot_radius", "item_radius", "item_footprint", "ray_range"):
            value = _attr_float(attrs, key, self.path, 0.0)
            if not np.isfinite(value) or value < 0:
                c.fail(f"{GROUP} attribute '{key}'", "is not a number >= 0.")
            self.scene[key] = value
        self.scene["item_colours"] = int(attrs.get("item_colours", 1))
        self.steps = steps.astype(np.int64)
        self.n_robots, self.n_items = n, m

    def _check_shape(self, c, name: str, obj, n: int) -> None:
        if name in _ROBOT_SERIES or name.startswith("state."):
            kinds, width = _ROBOT_SERIES.get(name, ("biuf", None))
            if obj.shape[1] != n or obj.dtype.kind not in kinds:
                c.fail(f"{GROUP}/{name}", f"is not one value per robot ({n}).")
            if width is not None and obj.shape[2:] != (width,):
                c.fail(f"{GROUP}/{name}", f"is not {width} values per robot.")
        elif name == "item_pos" and obj.shape[2:] != (2,):
            c.fail(f"{GROUP}/item_pos", "is not (x, y) per item.")

    @property
    def n_frames(self) -> int:
        """Number of recorded frames."""
        return len(self.steps)

    def index_of(self, step: int) -> int:
        """The last frame at or before `step` (the first frame if none is)."""
        i = int(np.searchsorted(self.steps, step, side="right")) - 1
        return max(0, min(i, self.n_frames - 1))

    def frames(self, start: int = 0, stop: int | None = None, stride: int = 1):
        """Frames `start:stop:stride` as a dict of arrays (first axis: frame)."""
        stop = self.n_frames if stop is None else min(stop, self.n_frames)
        sel = slice(max(0, start), stop, max(1, stride))
        out = {"step": self.steps[sel]}
        try:
            with h5py.File(self.path, "r", locking=False) as f:
                for name in self.series:
                    out[name] = f[f"{GROUP}/{name}"][sel]
        except (OSError, KeyError, ValueError, RuntimeError) as exc:
            raise RunFileError(f"{self.path}: frames cannot be read ({exc}).") from None
        return out

    def read(self, name: str) -> np.ndarray:
        """Every frame of one series (e.g. `fitness`, `state.led`)."""
        if name not in self.series:
            raise KeyError(f"{self.path}: no recorded series {name!r}")
        try:
            with h5py.File(self.path, "r", locking=False) as f:
                return f[f"{GROUP}/{name}"][()]
        except (OSError, KeyError, ValueError, RuntimeError) as exc:
            raise RunFileError(f"{self.path}: {name} cannot be read ({exc}).") from None

    def frame(self, i: int) -> dict[str, np.ndarray]:
        """Frame `i` (negative counts from the end) as a dict of arrays."""
        if not -self.n_frames <= i < self.n_frames:
            raise IndexError(f"{self.path}: no frame {i} ({self.n_frames} recorded)")
        i %= self.n_frames
        return {k: v[0] for k, v in self.frames(i, i + 1).items()}


def _ndim(name: str) -> int:
    return {"pose": 3, "item_pos": 3}.get(name, 2)
