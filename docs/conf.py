"""Sphinx configuration of the torchrl-hvac documentation (``make docs``)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))

import cli_page  # noqa: E402  (docs/cli_page.py: the CLI page from the real --help)

project = "torchrl-hvac"
author = "torchrl-hvac developers"
copyright = "2026, torchrl-hvac developers"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_generated_unused", "tutorials/README.txt"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]

autosummary_generate = True
autosummary_imported_members = False
# Document each name where it is defined: packages re-export through __all__, which would
# describe the same object twice.
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_typehints = "description"
# Types go beside the documented parameters only, so a parameter is listed once.
autodoc_typehints_description_target = "documented"
autodoc_member_order = "bysource"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# A dataclass's "Keyword Args:" are its __init__ parameters: render them as parameters, so the
# annotations above land beside their descriptions.
napoleon_custom_sections = [("Keyword Args", "params_style")]

html_theme = "furo"
html_title = "torchrl-hvac"

sphinx_gallery_conf = {
    "examples_dirs": "tutorials",
    "gallery_dirs": "auto_tutorials",
    "filename_pattern": r"/plot_",
    "abort_on_example_error": True,
    "download_all_examples": False,
    "show_memory": False,
    "within_subsection_order": "FileNameSortKey",
}


def setup(app):
    app.connect("builder-inited", lambda app: cli_page.write(Path(app.srcdir) / "cli.md"))
