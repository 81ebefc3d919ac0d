"""What the viewer page receives: plain JSON built from a run file.

`RunView(path)` opens a run file once and answers the page's questions:
`meta()` (the scene, the frame steps, the colour options, the swarm
fitness), `frames(start, count)` (a block of frames, read lazily from the
file), `robot(genome)` (fitness, parents and first-parent ancestry from the
phylogeny) and `network(genome)` (the genome's network with its layout).
Values that JSON cannot carry (NaN, inf) become `null`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from .. import networks
from ..errors import RunFileError
from ..store import RunData

#: frames per block the page asks for
CHUNK = 32
#: ancestors listed for a robot (the page says how many there are in all)
MAX_ANCESTORS = 200


def plain(values, digits: int | None = None):
    """An array as nested lists, non-finite floats as None."""
    a = np.asarray(values)
    if a.dtype.kind == "f":
        if digits is not None:
            a = np.round(a.astype(np.float64), digits)
        out = a.astype(object)
        out[~np.isfinite(a)] = None
        return out.tolist()
    if a.dtype.kind == "b":
        return a.astype(np.int8).tolist()
    return a.tolist()


def scene_json(scene: dict, world: str) -> dict:
    """The static scene (`behaviour.scene_of`, or a recording's) as JSON."""
    return {
        "world": world,
        "bounds": plain(scene["bounds"]),
        "segments": plain(scene["segments"], 2),
        "item_colour": plain(scene["item_colour"]),
        "item_colours": int(scene["item_colours"]),
        "robot_radius": float(scene["robot_radius"]),
        "item_radius": float(scene["item_radius"]),
    }


def _number(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


class RunView:
    """The viewer's view of one run file (see the module docstring)."""

    def __init__(self, path: str | Path):
        self.data = RunData(path)
        self.path = self.data.path
        self.rec = self.data.recording()
        if "pose" not in self.rec.series:
            raise RunFileError(
                f"{self.rec.path}: the recording has no robot poses ([record] "
                f"poses = false); there is nothing to show."
            )
        self._founders: dict[int, int] | None = None
        self._graph = None
        self._cache: dict[str, np.ndarray] = {}

    # -- the whole run -------------------------------------------------------------
    def meta(self) -> dict:
        """Scene, frame steps, series, colour options and swarm fitness."""
        data, rec = self.data, self.rec
        scene = rec.scene
        name = data.attrs.get("scenario_name", self.path.stem)
        title = data.scenario.get("scenario", {}).get("description") or name
        try:
            fitness = {
                "steps": plain(data.swarm_fitness_steps()),
                "values": plain(data.swarm_fitness, 6),
                "label": "swarm fitness",
            }
        except RunFileError:
            fitness = {"steps": [], "values": [], "label": "swarm fitness"}
        return {
            "file": self.path.name,
            "name": str(name),
            "title": str(title),
            "status": data.status,
            "seed": str(data.attrs.get("seed")),  # 64-bit: beyond JS numbers
            "total_steps": int(data.attrs.get("steps", 0)),
            "n_robots": rec.n_robots,
            "n_items": rec.n_items,
            "steps": plain(rec.steps),
            "chunk": CHUNK,
            "series": list(rec.series),
            "scene": {**scene_json(scene, scene["world"]), "every": scene["every"]},
            "colour_options": self.colour_options(),
            "fitness": fitness,
            "network_note": self.network_note(),
        }

    def network_note(self) -> str:
        """Why no genome of this run can be drawn as a network ('' if they can)."""
        genomes = self.data._lineage["genome"]
        if not len(genomes):
            return "no genome was logged"
        net = self.network(int(genomes[0]))
        if net["available"]:
            return ""
        return re.sub(r"^.*: genome -?\d+: ", "", net["reason"])

    def colour_options(self) -> list[dict]:
        """What robots can be coloured by, with the range or categories."""
        series = self.rec.series
        options = []
        if "state.led" in series:
            top = self._range("state.led")[1]
            options.append({"key": "led", "kind": "led", "categories": int(top) + 1})
        if "genome" in series:
            options += [
                {"key": "lineage", "kind": "lineage"},
                {"key": "genome", "kind": "genome"},
            ]
        if "fitness" in series:
            lo, hi = self._range("fitness")
            options.append(
                {"key": "fitness", "kind": "continuous", "lo": lo, "hi": hi,
                 "label": "fitness so far"}
            )  # fmt: skip
        for name in series:
            if not name.startswith("state.") or name == "state.led":
                continue
            lo, hi = self._range(name)
            kind = "continuous"
            if self._integer(name) and hi - lo < 20:
                kind = "categorical"
            options.append(
                {"key": name[6:], "kind": kind, "lo": lo, "hi": hi, "label": name[6:]}
            )
        return options

    def _integer(self, name: str) -> bool:
        return self._values(name).dtype.kind in "iub"

    def _values(self, name: str) -> np.ndarray:
        if name not in self._cache:
            self._cache[name] = self.rec.read(name)
        return self._cache[name]

    def _range(self, name: str) -> tuple[float, float]:
        values = np.asarray(self._values(name), float)
        finite = values[np.isfinite(values)]
        if not len(finite):
            return 0.0, 1.0
        return float(finite.min()), float(finite.max())

    # -- frames --------------------------------------------------------------------
    def frames(self, start: int, count: int = CHUNK) -> dict:
        """Frames `start` to `start + count` (clipped to the recording)."""
        start = max(0, int(start))
        count = max(1, min(int(count), 4096))
        return self.encode(self.rec.frames(start, start + count), start)

    def encode(self, block: dict, start: int = 0) -> dict:
        """A block of frames (arrays, first axis frame) as JSON lists."""
        out = {"start": start, "step": plain(block["step"])}
        for name, values in block.items():
            if name == "step":
                continue
            if name == "pose":
                pose = np.asarray(values, np.float64)
                pose[..., :2] = np.round(pose[..., :2], 2)
                pose[..., 2] = np.round(pose[..., 2], 3)
                out["pose"] = plain(pose)
            elif name == "item_pos":
                out[name] = plain(values, 1)
            else:
                out[name] = plain(values, 4)
        if "genome" in block:
            out["founder"] = plain(self._founder_of(block["genome"]))
        return out

    def _founder_of(self, genomes: np.ndarray) -> np.ndarray:
        if self._founders is None:
            self._founders = self.data.founders()
        f = self._founders
        flat = [f.get(g, g) for g in np.asarray(genomes).ravel().tolist()]
        return np.asarray(flat, np.int64).reshape(np.shape(genomes))

    # -- one genome ----------------------------------------------------------------
    def phylogeny(self):
        """The run's phylogeny (built once)."""
        if self._graph is None:
            self._graph = self.data.phylogeny()
        return self._graph

    def robot(self, genome: int) -> dict:
        """A genome's robot, birth, fitness, parents and first-parent line."""
        from .. import lineage

        graph = self.phylogeny()
        if genome not in graph:
            return {"genome": genome, "known": False}
        line = lineage.lineage(graph, genome)  # the genome first, then ancestors
        return {
            "genome": genome,
            "known": True,
            **self._node(graph, genome),
            "parents": sorted(int(p) for p in graph.predecessors(genome)),
            "ancestors": [
                {"genome": int(g), **self._node(graph, g)}
                for g in line[1 : MAX_ANCESTORS + 1]
            ],
            "n_ancestors": len(line) - 1,
        }

    @staticmethod
    def _node(graph, genome: int) -> dict:
        n = graph.nodes[genome]
        return {
            "robot": int(n.get("robot", -1)),
            "birth_step": int(n.get("birth_step", -1)),
            "fitness": _number(n.get("fitness", float("nan"))),
        }

    def network(self, genome: int) -> dict:
        """The genome's network and layout, or the reason there is none."""
        try:
            graph = networks.genome_graph(self.data, genome)
        except networks.NoNetwork as exc:
            return {"genome": genome, "available": False, "reason": str(exc)}
        return {"genome": genome, "available": True, **networks.as_json(graph)}
