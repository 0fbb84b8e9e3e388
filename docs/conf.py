"""Sphinx configuration of the cranegym documentation (``make docs``: strict, a warning fails the build)."""

import sys
from pathlib import Path

import cranegym

sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

project = "cranegym"
copyright = "cranegym developers, Apache-2.0"
author = "cranegym developers"
release = cranegym.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "cranegym_pages",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "requirements.txt"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
# Links to a page's sections by their titles (model.md#hook-block-and-rigging).
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "description"
# gymnasium's own docstrings of reset and step are not in a form docutils reads, and say nothing of the crane.
autodoc_inherit_docstrings = False
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = False

html_theme = "furo"
html_title = f"cranegym {release}"
# The Rust core's rustdoc (cargo doc -p cranegym-env --no-deps), copied beside the site by make docs.
html_extra_path: list[str] = []


def point_env_docstrings_to_their_pages(app, what, name, obj, options, lines):  # noqa: ANN001 (Sphinx's event signature)
    """An env's Gymnasium-style docstring (Markdown sections) is rendered on the env pages; the API entry links there."""
    if any(line.startswith("## Description") for line in lines):
        summary = lines[0]
        lines[:] = [summary, "", "The environment's sections are on the :doc:`environment pages </environments/index>`."]


def setup(app):  # noqa: ANN001
    app.connect("autodoc-process-docstring", point_env_docstrings_to_their_pages)
