"""Sphinx configuration of the labquake documentation.

Build: ``pip install -e ".[docs]"`` then ``sphinx-build -W --keep-going -b html docs
docs/_build/html`` (what ``tests/test_docs_build.py`` runs).  docs/README.md says why Sphinx
with MyST, and how the pages are organised.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))  # labquake_docs: the generated reference pages

import labquake_docs  # noqa: E402

import labquake  # noqa: E402  (installed: pip install -e ".[docs]")

project = "labquake"
author = "the labquake authors"
copyright = "the labquake authors, BSD-3-Clause"
release = labquake.__version__
version = release

extensions = [
    "myst_nb",  # MyST Markdown pages and Jupyter notebooks (it loads myst_parser itself)
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",  # the docstrings are numpydoc
    "labquake_docs",  # CLI reference from the parsers, scene keys from the dataclasses
]

# the pages: MyST Markdown (*.md, the existing GitHub-flavoured pages read unchanged),
# notebooks (*.ipynb, executed at every build) and the autosummary stubs (*.rst)
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
exclude_patterns = [
    "_build",
    "README.md",  # how to build these pages, for contributors (not part of the site)
    "**.ipynb_checkpoints",
    "jupyter_execute",
]
templates_path = ["_templates"]
# curly quotes, but "--" stays two hyphens (command options in prose, as on GitHub)
smartquotes_action = "qe"

# --- MyST ---------------------------------------------------------------------------
myst_enable_extensions = [
    "colon_fence",
    "deflist",
    "dollarmath",  # $...$ in the notebooks' Markdown (no existing page uses a $)
]
# "see detection.md#defaults"-style links resolve as on GitHub
myst_heading_anchors = 3

# --- notebooks: executed at every build, an error fails it -------------------------
nb_execution_mode = "force"
# per cell [s]; each tutorial runs in well under a minute.  The two that simulate
# (first_lab_quake, campaign_report) allow 900 s in their own metadata ("mystnb"), for
# numba's first compilation of the solver's kernels on a cold cache.
nb_execution_timeout = 180
# The tutorials' runs are a few hundred grains, below the size where the solver's contact
# kernel goes parallel: their kernels run on one thread, as each worker of labquake sweep
# does; more threads only wait on one another on a busy machine (the notebooks' kernels
# inherit this environment).
os.environ.setdefault("NUMBA_NUM_THREADS", "1")
nb_execution_raise_on_error = True
nb_execution_in_temp = True  # (a notebook that writes files leaves none in docs/)
nb_execution_show_tb = True
nb_merge_streams = True

# --- API reference ------------------------------------------------------------------
autosummary_generate = True
autosummary_ignore_module_all = False  # a package's public API is its __all__
autosummary_imported_members = False  # (a module without __all__: what it defines)
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # the numpydoc "Parameters" sections carry the types
autodoc_preserve_defaults = True  # show `threshold=0.05`, not a re-rendered repr
numpydoc_show_class_members = False  # the class template lists the members instead
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = False
numpydoc_xref_param_type = False  # no intersphinx (the build runs offline)

# --- cross-references: every one must resolve --------------------------------------
nitpicky = True
# The names of other packages (numpy, xarray, ObsPy, ...) stay code without a link: the
# build runs offline, so it has no intersphinx inventories to link them to.
EXTERNAL = r"(numpy|scipy|pandas|xarray|matplotlib|obspy|dask|distributed|h5py|numba)"
nitpick_ignore_regex = [(r"py:.*", EXTERNAL + r"(\..*)?")]
# References in docstrings to objects that the API reference does not document (private
# modules, a name without its module), let through while they wait to be fixed:
# {file: [(role, target), ...]}, e.g. {"catalog/cluster.py": [("py:func", "default_r_min")]}.
# None is waiting: a new one is best written at once as the documented name (what the
# package's __all__ exports: :func:`labquake.stats.mc_maxc`) or as plain ``code``.
# tests/test_docs_build.py fails once an entry is no longer in its file, so that it is
# removed here.
UNRESOLVED_REFERENCES = {}
nitpick_ignore = [ref for refs in UNRESOLVED_REFERENCES.values() for ref in refs]

# the modules of the API reference (api/index.md lists the same), each object documented
# once: where a higher module re-exports it (labquake.solver.Scene is
# labquake.solver.scenes.Scene), the lower module's page points there instead
API_MODULES = [
    "labquake.solver",
    "labquake.solver.scenes",
    "labquake.catalog",
    "labquake.catalog.synthetic",
    "labquake.catalog.sequences",
    "labquake.stats",
    "labquake.stats.plots",
    "labquake.data_schema",
]


def _reexported(modules: list[str]) -> dict[str, dict[str, str]]:
    """{module: {name: the module that documents it}} for the classes and functions that
    a module with fewer dots (then earlier in ``modules``) also exports."""
    home: dict[int, str] = {}
    out: dict[str, dict[str, str]] = {}
    for name in sorted(modules, key=lambda m: (m.count("."), modules.index(m))):
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr)
            if not (inspect.isclass(obj) or inspect.isroutine(obj)):
                continue
            if id(obj) in home:
                out.setdefault(name, {})[attr] = home[id(obj)]
            else:
                home[id(obj)] = name
    return out


autosummary_context = {
    "reexported": _reexported(API_MODULES),
    # the values of __all__ that are neither classes, functions nor modules, with the
    # notes of their source (autosummary finds only those documented where they are
    # imported)
    "constants": {m: labquake_docs.constants_rst(m) for m in API_MODULES},
    # the documented modules that a documented package holds (labquake.catalog.synthetic)
    "submodules": {
        parent: [m for m in API_MODULES if m.rsplit(".", 1)[0] == parent] for parent in API_MODULES
    },
}

# --- HTML ---------------------------------------------------------------------------
html_theme = "furo"
html_title = f"labquake {release}"
html_theme_options = {"navigation_with_keys": True}
