"""Sphinx configuration of the torchrl-hvac documentation (``make docs``)."""

import inspect
import sys
import warnings
from pathlib import Path

from docutils import nodes
from sphinx.ext import intersphinx
from sphinx.util import logging

logger = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))

import api_pages  # noqa: E402  (docs/api_pages.py: the API pages from the package)
import cli_page  # noqa: E402  (docs/cli_page.py: the CLI page from the real --help)
import inventories  # noqa: E402  (docs/inventories.py: offline intersphinx inventories)
import results_summary  # noqa: E402  (docs/results_summary.py: the results page's summary)

project = "torchrl-hvac"
author = "torchrl-hvac developers"
copyright = "2026, torchrl-hvac developers"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_generated", "tutorials/README.txt"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]

# Every reference must resolve: a renamed class or a typo fails the build.
nitpicky = True
intersphinx_mapping = inventories.mapping(
    ROOT / "docs" / "_inventories" / "python.inv", ROOT / "docs" / "_build" / "inventories"
)

# docs/api_pages.py writes the API pages (the tables need no stub pages of their own).
autosummary_generate = False
autodoc_default_options = {"show-inheritance": True, "ignore-module-all": True}
# A method without a docstring of its own is left out, rather than shown with TorchRL's text
# for the method it overrides.
autodoc_inherit_docstrings = False
autodoc_typehints = "description"
# Types go beside the documented parameters only, so a parameter is listed once.
autodoc_typehints_description_target = "documented"
autodoc_member_order = "bysource"
# Signatures show defaults as written (``ASSETS``), not evaluated on the build machine (its
# absolute paths).
autodoc_preserve_defaults = True
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# A dataclass's "Keyword Args:" are its __init__ parameters: render them as parameters, so the
# annotations above land beside their descriptions.
napoleon_custom_sections = [("Keyword Args", "params_style")]

html_theme = "furo"
html_title = "torchrl-hvac"
html_static_path = ["_static"]
html_css_files = ["custom.css"]

sphinx_gallery_conf = {
    "examples_dirs": "tutorials",
    "gallery_dirs": "auto_tutorials",
    "filename_pattern": r"/plot_",
    "abort_on_example_error": True,
    "download_all_examples": False,
    "show_memory": False,
    "within_subsection_order": "FileNameSortKey",
    # Figures also at twice the resolution, for high-density screens.
    "image_srcset": ["2x"],
}

# TorchRL's stock DQNTrainer announces a future change of its own hook stages on every run; the
# tutorial cannot act on it and the notice would print the build machine's paths.
warnings.filterwarnings(
    "ignore", message="The '(post_loss|optimizer)' hook stage", category=FutureWarning
)


def _generated_pages(app):
    cli_page.write(Path(app.srcdir) / "cli.md")
    api_pages.write(Path(app.srcdir))
    results_summary.write(Path(app.srcdir))


def _documented_spelling(app, env, node, contnode):
    """Links a reference to a package object spelled by a package that re-exports it
    (``torchrl_hvac.make_env``) to the entry under its documented name; an unqualified name
    (``QNet``) links when exactly one documented object has it, and the short spellings type
    hints use for other libraries (``TensorDictBase``, ``np.ndarray``, ``nn.Module``) link to
    their pages."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"]
    domain = env.get_domain("py")
    name = api_pages.documented_name(target)
    if name is None and not target.startswith("torchrl_hvac."):
        matches = [
            n for n, entry in domain.objects.items()
            if n.startswith("torchrl_hvac.") and n.endswith("." + target) and not entry.aliased
        ]
        name = matches[0] if len(matches) == 1 else None
    if (name is None and "." not in target) or target.startswith(("np.", "nn.")):
        external = inventories.public_name(target)
        if external is None:
            return None
        node = node.deepcopy()
        node["reftarget"] = external
        return intersphinx.missing_reference(app, env, node, contnode)
    if name is None or name == target:
        return None
    return domain.resolve_xref(env, node["refdoc"], app.builder, "obj", name, node, contnode)


def _public_bases(app, name, obj, options, bases):
    """Shows a private base class (``_EpisodicFault``) as the public classes it derives from."""

    def public(base):
        if not base.__name__.startswith("_"):
            return [base]
        return [ancestor for parent in base.__bases__ for ancestor in public(parent)]

    bases[:] = list(dict.fromkeys(ancestor for base in list(bases) for ancestor in public(base)))


def _figures(app, doctree):
    """A Markdown image alone in its paragraph (the reports' figures) becomes a figure: its alt
    text is the caption, and it links to the full-size file."""
    for image in list(doctree.findall(nodes.image)):
        paragraph = image.parent
        if not isinstance(paragraph, nodes.paragraph) or len(paragraph.children) != 1:
            continue
        image["width"] = "100%"  # a sized image links to its full-size file
        figure = nodes.figure("", image.deepcopy())
        if image.get("alt"):
            figure += nodes.caption(image["alt"], image["alt"])
        doctree.set_id(figure)
        paragraph.replace_self(figure)


def _no_build_paths(app, exception):
    """Fails the build where a page shows the build machine's checkout path (a default
    evaluated at import, a warning printed by a tutorial)."""
    if exception is not None or app.builder.format != "html":
        return
    for page in Path(app.outdir).rglob("*.html"):
        if "_modules" not in page.parts and str(ROOT) in page.read_text(errors="ignore"):
            logger.warning("%s shows the build path %s", page.relative_to(app.outdir), ROOT)


def _init_signature(app, what, name, obj, options, signature, return_annotation):
    """TorchRL's and tensordict's metaclasses hide a class's ``__init__`` behind
    ``(*args, **kwargs)``; show the real parameters instead."""
    if what != "class" or signature != "(*args, **kwargs)" or "__init__" not in vars(obj):
        return None
    # Without annotations, as every other signature here (the types go in the descriptions).
    parameters = [
        p.replace(annotation=inspect.Parameter.empty)
        for p in list(inspect.signature(obj.__init__).parameters.values())[1:]
    ]
    return str(inspect.Signature(parameters)), return_annotation


def setup(app):
    app.connect("autodoc-process-signature", _init_signature)
    app.connect("build-finished", _no_build_paths)
    app.connect("doctree-read", _figures)
    app.connect("autodoc-process-bases", _public_bases)
    app.connect("builder-inited", _generated_pages)
    app.connect("missing-reference", _documented_spelling)
