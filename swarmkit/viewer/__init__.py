"""The browser viewer: `swarmkit view`, its export and the live view.

- `payload`: the JSON the page receives, built from a run file (`RunView`);
- `server`: the HTTP server on 127.0.0.1 and its routes;
- `export`: one self-contained HTML file (and `RunData.show()`);
- `live`: the observer that shares a running simulation's newest frame;
- `static/`: the page, its script and style (package data, no network use).
"""
