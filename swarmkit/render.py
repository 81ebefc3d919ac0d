"""Drawing recorded frames: snapshots for papers, frames for videos.

`FrameRenderer(run)` draws the recording of a run file (`RunData`) with
matplotlib: the walls, the items in their colours, every robot as an
oriented disc coloured by an attribute, optional trails, the step, and a
strip of the swarm fitness with a cursor at the frame's step. One figure is
kept and its artists updated, so a video costs one redraw per frame.

Colour by (`colour_by`):

- `led`: the LED colour each robot shows (`state.led`), in the items'
  palette, so a robot showing an item's colour looks like that item;
- `lineage`: the founder each robot's genome descends from (first parents);
- `genome`: the genome itself (robots running the same genome share a colour);
- `fitness`: its fitness so far in the current evaluation (a colour bar);
- any recorded state name (`energy` for `state.energy`): a colour bar, or
  categories for integer states;
- `auto` (default): `led` if recorded, else `lineage`.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection, LineCollection  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from .errors import SwarmkitError  # noqa: E402

CATEGORICAL = plt.cm.tab20
CONTINUOUS = plt.cm.viridis


def item_palette(colours: int):
    """RGBA per colour index: red to green, as the LED colours (thesis ch. 6)."""
    if colours <= 1:
        return np.array([[0.55, 0.55, 0.55, 1.0]])
    return plt.cm.RdYlGn(np.linspace(0.0, 1.0, colours))


def _discs(ax, count: int, radius: float, **style) -> EllipseCollection:
    """`count` discs of `radius` in data units, placed later by offsets."""
    return EllipseCollection(
        np.full(count, 2 * radius), np.full(count, 2 * radius), np.zeros(count),
        units="xy", offsets=np.zeros((count, 2)), offset_transform=ax.transData,
        **style,
    )  # fmt: skip


class FrameRenderer:
    """One figure drawing the frames of a run's recording (see the module doc).

    :param run: a `swarmkit.store.RunData` with a recording.
    :param colour_by: see the module docstring.
    :param trails: frames of past positions drawn behind each robot.
    :param size: figure side in pixels (at `dpi`).
    :param legend: draw a legend or colour bar (snapshots; off for videos).
    """

    def __init__(
        self,
        run,
        colour_by="auto",
        trails=0,
        size=800,
        dpi=100,
        legend=True,
        strip=True,
        title=None,
    ):
        self.run = run
        self.rec = run.recording()
        if "pose" not in self.rec.series:
            raise SwarmkitError(
                f"{self.rec.path}: the recording has no robot poses ([record] "
                f"poses = false); there is nothing to draw."
            )
        self.trails = max(0, int(trails))
        self.colour_by = self._choose(colour_by)
        self._prepare_colours()
        self.fig = plt.figure(
            figsize=(size / dpi, size / dpi * (1.2 if strip else 1)), dpi=dpi
        )
        self._layout(strip, legend, title)
        self._trail: list[np.ndarray] = []

    # -- colours -------------------------------------------------------------------
    def _choose(self, colour_by: str) -> str:
        series = self.rec.series
        if colour_by == "auto":
            return "led" if "state.led" in series else "lineage"
        if colour_by in ("lineage", "genome") and "genome" not in series:
            raise SwarmkitError(
                f"{self.rec.path}: --colour-by {colour_by} needs recorded genomes."
            )
        if colour_by in ("lineage", "genome"):
            return colour_by
        name = colour_by if colour_by == "fitness" else f"state.{colour_by}"
        if name not in series:
            states = sorted(s[6:] for s in series if s.startswith("state."))
            raise SwarmkitError(
                f"{self.rec.path}: cannot colour by {colour_by!r}: it was not "
                f"recorded. Choose led, lineage, genome, fitness or a recorded "
                f"state ({', '.join(states) or 'none'})."
            )
        return colour_by

    def _prepare_colours(self) -> None:
        scene = self.rec.scene
        self.palette = item_palette(scene["item_colours"])
        self.norm = None
        self.categories: list[tuple[str, np.ndarray]] = []
        key = self.colour_by
        if key == "lineage":
            self.founder = self.run.founders()
        elif key not in ("genome",):
            name = "fitness" if key == "fitness" else f"state.{key}"
            values = self.rec.frames()[name]
            if key == "led":
                self.categories = [
                    (f"colour {k}", self.palette[k % len(self.palette)])
                    for k in range(int(values.max()) + 1)
                ]
            elif values.dtype.kind in "iub" and values.max() - values.min() < 20:
                lo = int(values.min())
                self.categories = [
                    (f"{key} {k}", CATEGORICAL(k % 20))
                    for k in range(lo, int(values.max()) + 1)
                ]
                self._offset = lo
            else:
                lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
                self.norm = matplotlib.colors.Normalize(lo, hi if hi > lo else lo + 1)
            self._values_name = name

    def colours(self, frame: dict) -> np.ndarray:
        """RGBA per robot for one frame."""
        key = self.colour_by
        if key == "lineage":
            roots = np.array(
                [self.founder.get(int(g), int(g)) for g in frame["genome"]]
            )
            return CATEGORICAL(roots % 20)
        if key == "genome":
            return CATEGORICAL((frame["genome"] * 7919) % 20)
        values = frame[self._values_name]
        if key == "led":
            return self.palette[np.clip(values, 0, None) % len(self.palette)]
        if self.categories:
            return CATEGORICAL((values - self._offset) % 20)
        return CONTINUOUS(self.norm(values))

    # -- layout --------------------------------------------------------------------
    def _layout(self, strip: bool, legend: bool, title) -> None:
        scene = self.rec.scene
        fig = self.fig
        self.ax = fig.add_axes(
            [0.02, 0.2 if strip else 0.02, 0.96, 0.76 if strip else 0.92]
        )
        ax = self.ax
        x0, y0, x1, y1 = scene["bounds"]
        pad = 0.02 * max(x1 - x0, y1 - y0)
        ax.set_xlim(x0 - pad, x1 + pad)
        # image coordinates (y down, as Roborobo); room below for the scale bar
        ax.set_ylim(y1 + 3.5 * pad, y0 - pad)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        for side in ax.spines.values():
            side.set_visible(False)
        seg = scene["segments"]
        ax.add_collection(LineCollection(seg.reshape(-1, 2, 2), colors="0.15", lw=1.2))
        r, item_r = scene["robot_radius"], scene["item_radius"]
        n, m = self.rec.n_robots, self.rec.n_items
        self.items = _discs(
            ax, m, item_r,
            facecolors=self.palette[scene["item_colour"] % len(self.palette)],
            edgecolors="none", alpha=0.85,
        )  # fmt: skip
        ax.add_collection(self.items)
        self.trail_lines = LineCollection([], lw=0.8, alpha=0.35)
        ax.add_collection(self.trail_lines)
        self.bodies = _discs(
            ax,
            n,
            r,
            edgecolors="black",
            linewidths=0.5,
        )
        ax.add_collection(self.bodies)
        self.headings = LineCollection([], colors="black", lw=0.9)
        ax.add_collection(self.headings)
        self.clock = ax.text(
            x0,
            y1 + 2.2 * pad,
            "",
            va="center",
            ha="left",
            fontsize=9,
            family="monospace",
        )
        self._scale_bar(x0, y0, x1, y1)
        if title:
            ax.set_title(title, fontsize=10)
        self.strip = self._fitness_strip() if strip else None
        if legend:
            self._legend()

    def _scale_bar(self, x0, y0, x1, y1) -> None:
        width = x1 - x0
        length = 10 ** np.floor(np.log10(width / 4))
        for k in (5, 2, 1):
            if k * length <= width / 4:
                length *= k
                break
        xs, ys = x1 - length, y1 + 0.05 * width  # below the arena, right-aligned
        self.ax.plot(
            [xs, xs + length], [ys, ys], color="black", lw=2.5, solid_capstyle="butt"
        )
        self.ax.text(
            xs - 0.01 * width, ys, f"{length:g} px", ha="right", va="center", fontsize=8
        )

    def _fitness_strip(self):
        run = self.run
        ax = self.fig.add_axes([0.1, 0.05, 0.86, 0.11])
        ax.plot(run.swarm_fitness_steps(), run.swarm_fitness, color="0.3", lw=1)
        ax.set_xlim(0, max(run.attrs["steps"], 1))
        ax.set_ylabel("swarm fitness", fontsize=7)
        ax.set_xlabel("step", fontsize=7, labelpad=1)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        return ax.axvline(0, color="tab:red", lw=1)

    def _legend(self) -> None:
        key = self.colour_by
        if self.norm is not None:
            label = "fitness so far" if key == "fitness" else key
            bar = self.fig.colorbar(
                matplotlib.cm.ScalarMappable(self.norm, CONTINUOUS),
                ax=self.ax,
                fraction=0.04,
                pad=0.01,
            )
            bar.set_label(label, fontsize=8)
            return
        if self.categories:
            handles = [Patch(color=c, label=lab) for lab, c in self.categories]
            title = "LED colour" if key == "led" else key
        else:
            handles = [
                Patch(
                    color="white",
                    label="colour = founder lineage"
                    if key == "lineage"
                    else "colour = genome",
                )
            ]
            title = None
        self.ax.legend(
            handles=handles,
            title=title,
            fontsize=7,
            title_fontsize=8,
            loc="upper left",
            bbox_to_anchor=(1.0, 1.0),
            frameon=False,
        )

    # -- drawing -------------------------------------------------------------------
    def draw(self, i: int) -> dict:
        """Draw frame `i`; return the frame's arrays (for checks)."""
        frame = self.rec.frame(i)
        pose = frame["pose"].astype(float)
        colours = self.colours(frame)
        self.bodies.set_offsets(pose[:, :2])
        self.bodies.set_facecolors(colours)
        r = self.rec.scene["robot_radius"]
        tips = pose[:, :2] + r * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], 1)
        self.headings.set_segments(np.stack([pose[:, :2], tips], 1))
        # the heading in black on light discs, in white on dark ones
        luminance = colours[:, :3] @ np.array([0.299, 0.587, 0.114])
        shade = np.where(luminance > 0.5, 0.0, 1.0)
        self.headings.set_colors(np.stack([shade, shade, shade], 1))
        if "item_pos" in frame:
            active = frame["item_active"]
            self.items.set_offsets(frame["item_pos"])
            alpha = np.where(active, 0.85, 0.0)
            colours = self.palette[self.rec.scene["item_colour"] % len(self.palette)]
            colours = colours.copy()
            colours[:, 3] = alpha
            self.items.set_facecolors(colours)
        if self.trails:
            self._trail.append(pose[:, :2].copy())
            self._trail = self._trail[-(self.trails + 1) :]
            paths = np.stack(self._trail, 1)  # (N, T, 2)
            self.trail_lines.set_segments(list(paths))
            self.trail_lines.set_colors(self.colours(frame))
        step = int(frame["step"])
        self.clock.set_text(f"step {step:,}")
        if self.strip is not None:
            self.strip.set_xdata([step, step])
        return frame

    def rgb(self) -> np.ndarray:
        """The figure as an (H, W, 3) uint8 image."""
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()

    def save(self, path) -> None:
        """Write the figure (PNG, PDF, SVG: by the suffix)."""
        self.fig.savefig(path, dpi=self.fig.dpi, bbox_inches="tight")

    def close(self) -> None:
        plt.close(self.fig)
