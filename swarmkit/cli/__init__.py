"""The `swarmkit` command: one module per group of commands, a thin `main`.

- `running`: run, validate;
- `inspecting`: info, plugins;
- `analysis`: report, phylogeny, network;
- `watching`: snapshot, replay;
- `viewing`: view (and the live view of `run --view`);
- `authoring`: new-plugin.

Domain errors (`SwarmkitError`) become one-paragraph messages and a
non-zero exit here, and only here; the library raises them.
"""

from __future__ import annotations

from . import analysis, authoring, inspecting, running, viewing, watching  # noqa: F401
from .base import main

__all__ = ["main"]
