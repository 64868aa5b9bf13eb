"""Sphinx configuration of the bondshift documentation (``make docs``; CI builds it too).

Why Sphinx rather than MkDocs (with mkdocstrings):

* the docstrings are numpy style with ``Parameters`` / ``Returns`` / ``Raises`` sections and
  ``:class:`` / ``:func:`` roles; ``sphinx.ext.napoleon`` renders exactly that, and autodoc
  resolves each role to the object it names (mkdocstrings' numpy parser does not resolve reST
  roles);
* the math (``:math:`` and ``.. math::`` in docstrings, ``$...$`` in the guides and notebooks)
  is rendered by MathJax (``sphinx.ext.mathjax``) from the same sources;
* nitpicky mode (``-n``) with warnings as errors (``-W``) makes a broken cross-reference, a
  section napoleon cannot parse or a missing page a build failure, which is what CI checks;
  MkDocs has no equivalent check for references inside docstrings;
* the guides' code runs: ``sphinx.ext.doctest`` executes every ``testcode`` block and compares
  its ``testoutput`` (``sphinx-build -b doctest``, run by ``make docs`` and CI);
* the guides and the pages the other engineers write (``docs/sweeps.md``, ``docs/experiments.md``,
  ``docs/export.md``) stay Markdown through MyST (``myst_parser``).

No intersphinx: CI reaches PyPI only, so the inventories of numpy, scipy, sympy, CasADi and
Python cannot be fetched at build time, and none are shipped.  References to their types are
listed in ``nitpick_ignore_regex`` below (each by module, with the reason), so every reference
to bondshift's own objects is still checked.

The API pages (``docs/api/``) and the notebook pages (``docs/notebooks/``) are generated at build
time by ``docs/_ext/bondshift_docs.py`` (git-ignored folders).  The notebooks are executed as
plain Python (no Jupyter kernel: myst-nb or nbsphinx would need jupyter, ipykernel and a kernel
start per notebook, and their own execution cache); their printed outputs and figures are
cached in ``docs/_build/.notebooks`` keyed by the sources' hash.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

project = "bondshift"
author = "the bondshift developers"
copyright = "the bondshift developers, MIT licence"
release = version = "0.1.0"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.doctest",
    "myst_parser",
    "bondshift_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "**/README.md"]
html_theme = "furo"
html_title = "bondshift"
html_static_path: list[str] = []
templates_path: list[str] = []

# ----------------------------------------------------------------------------- MyST
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3  # [text](#a-heading) links inside docs/sweeps.md, docs/experiments.md

# ----------------------------------------------------------------------------- autodoc
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "description"  # hints beside each parameter, signatures stay readable
autodoc_typehints_description_target = "documented_params"
autodoc_class_signature = "separated"
autosummary_generate = False  # the pages are written by bondshift_docs, not autosummary
python_use_unqualified_type_names = True

napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
napoleon_use_ivar = True

# ----------------------------------------------------------------------------- doctest
doctest_test_doctest_blocks = ""  # only the guides' testcode blocks, not the docstrings' >>> examples
doctest_global_setup = f"""
import os
from pathlib import Path
ROOT = Path({str(ROOT)!r})  # the repository: the guides read examples/ from it
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("BONDSHIFT_CACHE", str(ROOT / ".bondshift-cache"))
"""

# ----------------------------------------------------------------------------- nitpicky
nitpicky = True
# Third-party and standard-library types named in signatures and docstrings: with no intersphinx
# inventory (see the header) Sphinx cannot link them, so they are accepted unlinked, by module.
_THIRD_PARTY = [
    "numpy",
    "np",
    "scipy",
    "sympy",
    "sp",
    "casadi",
    "ca",
    "pandas",
    "pd",
    "pyarrow",
    "matplotlib",
    "networkx",
    "nx",
    "dask",
    "distributed",
    "control",
    "daqp",
    "jsonschema",
    "yaml",
    "typer",
    "click",
    "rich",
]
_STDLIB = [
    "pathlib",
    "collections",
    "os",
    "io",
    "enum",
    "types",
    "typing",
    "dataclasses",
    "concurrent",
    "subprocess",
    "threading",
    "argparse",
    "datetime",
    "fractions",
    "decimal",
    "numbers",
    "tomllib",
    "ast",
    "json",
    "csv",
    "open",
]
nitpick_ignore_regex = [
    (r"py:.*", rf"({'|'.join(_THIRD_PARTY + _STDLIB)})(\..*)?"),
    # numpydoc type-spec phrases: "dict of str to X" (split at "of", not at "to") and literal
    # values ({"csv", "json"})
    (r"py:class", r"str to .*"),
    (r"py:class", r'\{?"[^"]*"\}?'),
]

# The numpy docstring vocabulary in type specs ("mapping of str to float, optional", "path-like",
# "array_like", "shape (n,)"): words, not types; napoleon leaves them to the type field, which
# would look each up as a class.
nitpick_ignore = [
    ("py:class", word)
    for word in ["optional", "mapping", "iterable", "sequence", "callable", "path-like", "array_like",
                 "array-like", "shape", "default", "scalar", "function"]
]

import doctest as _doctest  # noqa: E402

# the guides' outputs are compared with runs of whitespace normalised (table columns, wrapped lines)
doctest_default_flags = _doctest.ELLIPSIS | _doctest.NORMALIZE_WHITESPACE | _doctest.DONT_ACCEPT_TRUE_FOR_1
