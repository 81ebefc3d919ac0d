"""One self-contained HTML file of a run: the viewer with its data inside.

`export_html(path, max_mb=10)` embeds the page's script and style and the
run's data in one file that opens in any browser, offline, with no server:
for an email or a paper's supplementary material. To stay under the size
cap it keeps every k-th recorded frame (the smallest k that fits; the page
says so); it always carries the scene, the swarm fitness, the first-parent
ancestry of every genome shown and, when the controller draws its genomes
as networks, the networks of the genomes in the last frame.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

from .. import networks
from ..errors import SwarmkitError
from .payload import RunView
from .server import static_text

#: the default size cap, in MB (10^6 bytes): most mail servers take 10-25 MB
DEFAULT_MAX_MB = 10.0


def _dumps(payload) -> str:
    return json.dumps(payload, allow_nan=False, separators=(",", ":"))


def _phylogeny(view: RunView, genomes) -> dict:
    """genome -> [robot, birth step, fitness, parents] along first parents."""
    graph, table = view.phylogeny(), {}
    for g in sorted(set(genomes)):
        while g in graph and str(g) not in table:
            n = graph.nodes[g]
            parents = sorted(int(p) for p in graph.predecessors(g))
            fit = n.get("fitness", float("nan"))
            table[str(g)] = [
                int(n.get("robot", -1)), int(n.get("birth_step", -1)),
                fit if math.isfinite(fit) else None, parents,
            ]  # fmt: skip
            if not parents:
                break
            g = parents[0]
    return table


def _networks(view: RunView, genomes, budget: int) -> tuple[dict, str]:
    out, used = {}, 0
    for g in sorted(set(genomes)):
        try:
            graph = networks.genome_graph(view.data, g)
        except networks.NoNetwork as exc:
            return out, str(exc)
        net = networks.as_json(graph)
        size = len(_dumps(net))
        if used + size > budget:
            return out, "this export keeps networks within its size cap; open the "
        out[str(g)], used = net, used + size
    return out, ""


def export_html(path, max_mb: float = DEFAULT_MAX_MB) -> str:
    """The viewer page for the run file `path`, data embedded, under `max_mb`."""
    cap = int(max_mb * 1e6)
    view = RunView(path)
    rec = view.rec
    page = static_text("index.html")
    assets = len(page) + len(static_text("viewer.js")) + len(static_text("viewer.css"))
    meta = view.meta()
    block = view.frames(0, min(rec.n_frames, 16))
    genomes = [g for row in block.get("genome", []) for g in row]
    per_frame = len(_dumps(block)) / max(1, len(block["step"]))
    fixed = assets + len(_dumps(meta)) + 1000
    if fixed + 2 * per_frame > cap:
        raise SwarmkitError(
            f"{view.path}: even two frames do not fit in {max_mb:g} MB "
            f"(the page, scene and fitness take {fixed / 1e6:.3g} MB, a frame "
            f"{per_frame / 1e6:.3g} MB); raise --max-size."
        )
    last = rec.frame(-1)
    final = last["genome"].tolist() if "genome" in last else []
    nets, note = _networks(view, final, int(0.2 * (cap - fixed)))
    if note.endswith("open the "):
        note += f"run file with `swarmkit view {view.path.name}` for the others"
    fixed += len(_dumps(nets))
    # frames and ancestry share the rest; ancestry grows slowly with frames
    stride = max(1, math.ceil(rec.n_frames * per_frame / (0.8 * (cap - fixed))))
    while True:
        frames = view.encode(rec.frames(0, None, stride))
        shown = [g for row in frames.get("genome", []) for g in row] + genomes
        phylogeny = _phylogeny(view, shown) if "genome" in frames else {}
        meta["steps"] = frames["step"]
        meta["decimated"] = stride if stride > 1 else None
        meta["recorded_frames"] = rec.n_frames
        meta["chunk"] = max(1, len(frames["step"]))
        run = {"meta": meta, "frames": frames, "phylogeny": phylogeny,
               "networks": nets, "network_note": note}  # fmt: skip
        data = _dumps({"run": run}).replace("</", "<\\/")
        if fixed + len(data) <= cap or len(frames["step"]) <= 2:
            break
        stride = max(stride + 1, math.ceil(stride * (len(data) + fixed) / cap * 1.05))
    return _inline(page, data)


def _inline(page: str, data: str) -> str:
    style = f"<style>\n{static_text('viewer.css')}</style>"
    script = (
        f'<script id="swarmkit-data" type="application/json">{data}</script>\n'
        f"<script>\n{static_text('viewer.js')}</script>"
    )
    page = page.replace('<link rel="stylesheet" href="/static/viewer.css">', style)
    return page.replace('<script src="/static/viewer.js"></script>', script)


def write_export(path, out, max_mb: float = DEFAULT_MAX_MB) -> Path:
    """Write `export_html(path)` to `out`; return the written path."""
    out = Path(out)
    html = export_html(path, max_mb)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(html, encoding="utf-8")
    tmp.replace(out)
    return out


class InlineViewer:
    """A self-contained viewer page that Jupyter shows inline (an iframe)."""

    def __init__(self, page: str, height: int = 760):
        self.page = page
        self.height = int(height)

    def _repr_html_(self) -> str:
        return (
            f'<iframe srcdoc="{html.escape(self.page, quote=True)}" '
            f'style="width:100%;height:{self.height}px;border:0" '
            f'sandbox="allow-scripts"></iframe>'
        )

    def save(self, path) -> Path:
        """Write the page to `path` (an .html file)."""
        path = Path(path)
        path.write_text(self.page, encoding="utf-8")
        return path
