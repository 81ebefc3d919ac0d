"""Sphinx configuration of swarmkit's documentation site.

Build it with `sphinx-build -W -n docs site` (warnings, broken links and
unresolved references are errors; the test suite builds it the same way)
and open `site/index.html`. The pages are the Markdown files of this folder,
read by MyST; the API reference pages (api/) pull the docstrings of the
public classes, functions and hooks with autodoc.
"""

from __future__ import annotations

project = "swarmkit"
author = "the swarmkit developers"
copyright = "2026, the swarmkit developers"

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.viewcode"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]

# GitHub-style heading anchors, so `page.md#section` links work both on the
# site and when the Markdown is read on its own.
myst_heading_anchors = 4
myst_enable_extensions = ["colon_fence", "deflist"]

# Docstrings are written with single backticks for code, as in Markdown.
default_role = "code"
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_class_signature = "mixed"
autodoc_default_options = {"members": True, "show-inheritance": True}

# The build has no network, so other projects' inventories (intersphinx)
# are not available: references into them cannot be resolved and are not
# reported. Every reference into swarmkit itself must resolve.
_EXTERNAL = (
    r"(np|numpy|h5py|nx|networkx|attrs|attr|pluggy|pd|pandas|click|scipy|"
    r"collections|typing|pathlib|os|io|types|concurrent|subprocess|threading|"
    r"multiprocessing|distributed|dask|matplotlib|rich)(\..*)?"
)
nitpick_ignore_regex = [(r"py:.*", _EXTERNAL)]

html_theme = "furo"
html_title = "swarmkit"
html_static_path: list[str] = []
