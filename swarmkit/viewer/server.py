"""The viewer's web server: the page, its assets and a small JSON API.

Python's standard `http.server` (a `ThreadingHTTPServer`) is enough for one
person's browser on the same machine, so the viewer adds no dependency. It
listens on 127.0.0.1 only. Routes (all GET):

- `/` the page; `/static/<file>` its script and style (package data);
- `/api/runs` the runs on offer (one file, or an experiment folder's runs)
  and whether a live run is being shown;
- `/api/meta?run=K`, `/api/frames?run=K&start=I&count=C`,
  `/api/robot?run=K&genome=G`, `/api/network?run=K&genome=G`: see
  `payload.RunView`;
- `/api/live?since=S` the newest frame of a live run (see `live.LiveFeed`).

Errors come back as JSON `{"error": "..."}` with status 400/404, and the
page shows them; nothing a request asks for can read outside the files on
offer, and a request whose Host is not 127.0.0.1 or localhost (DNS
rebinding) is refused.
"""

from __future__ import annotations

import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from urllib.parse import parse_qs, urlparse

from ..errors import SwarmkitError
from .payload import RunView

STATIC_TYPES = {
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".html": "text/html; charset=utf-8",
}


def static_text(name: str) -> str:
    """One of the page's assets, shipped in the package."""
    return resources.files(__package__).joinpath("static", name).read_text("utf-8")


def runs_of(target: Path) -> list[dict]:
    """The run files a viewer offers for `target` (a file or a folder)."""
    target = Path(target)
    if not target.is_dir():
        return [{"key": "0", "file": str(target), "label": target.name}]
    from ..experiment import index_entry_path, read_index

    rows, seen = [], set()
    for row in read_index(target):
        path = index_entry_path(target, row["file"])
        if path is None or not path.exists() or path in seen:
            continue
        seen.add(path)
        label = f"{row.get('condition', '')} · replicate {row.get('replicate', '?')}"
        rows.append({"file": str(path), "label": label.strip(" ·")})
    if not rows:  # a plain folder of run files
        for path in sorted(target.glob("*.h5")):
            rows.append({"file": str(path), "label": path.name})
    if not rows:
        raise SwarmkitError(f"{target}: no run files to view in this folder.")
    return [{"key": str(i), **row} for i, row in enumerate(rows)]


class Viewer:
    """The runs on offer and their opened views (opened on first use)."""

    def __init__(self, target: Path | None, live=None):
        self.live = live
        self.target = target
        self._runs = runs_of(target) if target is not None else []
        self._views: dict[str, RunView] = {}
        self._lock = threading.Lock()

    def runs(self) -> dict:
        """The run list the page starts from."""
        if self.live is not None and self.live.finished_path and not self._runs:
            path = Path(self.live.finished_path)
            self._runs = [{"key": "0", "file": str(path), "label": path.name}]
        return {
            "runs": [{"key": r["key"], "label": r["label"]} for r in self._runs],
            "live": self.live is not None,
        }

    def view(self, key: str) -> RunView:
        """The opened run `key` (SwarmkitError if it cannot be shown)."""
        with self._lock:
            if key not in self._views:
                match = [r for r in self._runs if r["key"] == key]
                if not match:
                    raise KeyError(f"no run {key!r}")
                self._views[key] = RunView(match[0]["file"])
            return self._views[key]


def _int(query: dict, name: str, default: int | None = None) -> int:
    values = query.get(name)
    if not values:
        if default is None:
            raise ValueError(f"missing parameter {name!r}")
        return default
    return int(values[0])


class Handler(BaseHTTPRequestHandler):
    """Answers the page's requests from the server's `Viewer`."""

    server_version = "swarmkit-viewer"

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass  # the terminal belongs to the run's progress, not to access logs

    def do_GET(self):  # noqa: N802 - the base class's name
        url = urlparse(self.path)
        query = parse_qs(url.query)
        viewer: Viewer = self.server.viewer
        port = self.server.server_address[1]
        if self.headers.get("Host") not in (f"127.0.0.1:{port}", f"localhost:{port}"):
            # a page elsewhere that rebinds its name to 127.0.0.1 gets nothing
            return self._error(HTTPStatus.FORBIDDEN, "unexpected Host header")
        try:
            if url.path in ("/", "/index.html"):
                return self._text(static_text("index.html"), ".html")
            if url.path.startswith("/static/"):
                name = url.path[len("/static/") :]
                if name not in ("viewer.js", "viewer.css"):
                    return self._error(HTTPStatus.NOT_FOUND, "no such file")
                return self._text(static_text(name), Path(name).suffix)
            if url.path == "/api/runs":
                return self._json(viewer.runs())
            if url.path == "/api/live":
                if viewer.live is None:
                    return self._error(HTTPStatus.NOT_FOUND, "no live run")
                return self._json(viewer.live.poll(_int(query, "since", -1)))
            return self._api(viewer, url.path, query)
        except (KeyError, ValueError) as exc:
            return self._error(HTTPStatus.BAD_REQUEST, str(exc).strip("'\""))
        except SwarmkitError as exc:
            return self._error(HTTPStatus.BAD_REQUEST, str(exc))
        except (BrokenPipeError, ConnectionResetError):
            return None  # the page went away; nothing to answer

    def _api(self, viewer: Viewer, path: str, query: dict):
        handlers = {
            "/api/meta": lambda v: v.meta(),
            "/api/frames": lambda v: v.frames(
                _int(query, "start", 0), _int(query, "count", 32)
            ),
            "/api/robot": lambda v: v.robot(_int(query, "genome")),
            "/api/network": lambda v: v.network(_int(query, "genome")),
        }
        if path not in handlers:
            return self._error(HTTPStatus.NOT_FOUND, f"no such page {path}")
        view = viewer.view(query.get("run", ["0"])[0])
        return self._json(handlers[path](view))

    def _json(self, payload) -> None:
        body = json.dumps(payload, allow_nan=False, separators=(",", ":"))
        self._send(HTTPStatus.OK, body.encode(), "application/json")

    def _text(self, text: str, suffix: str) -> None:
        self._send(HTTPStatus.OK, text.encode(), STATIC_TYPES[suffix])

    def _error(self, status: HTTPStatus, message: str) -> None:
        body = json.dumps({"error": message}).encode()
        self._send(status, body, "application/json")

    def _send(self, status, body: bytes, ctype: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)


class ViewerServer(ThreadingHTTPServer):
    """An HTTP server on 127.0.0.1 for one `Viewer`; `url` once bound."""

    daemon_threads = True

    def __init__(self, viewer: Viewer, port: int = 0):
        super().__init__(("127.0.0.1", port), Handler)
        self.viewer = viewer

    @property
    def url(self) -> str:
        """The address to open in a browser."""
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"

    def start(self) -> threading.Thread:
        """Serve in a daemon thread (the caller keeps running)."""
        thread = threading.Thread(
            target=self.serve_forever, name="swarmkit-viewer", daemon=True
        )
        thread.start()
        return thread
