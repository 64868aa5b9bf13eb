"""Inline display for the notebooks: figures and LaTeX under Jupyter, plain text when run as a script.

The notebooks (``notebooks/*.py``, jupytext percent scripts) are also plain Python scripts run by
the tests and the documentation's runner; these two helpers show what they make inline under
IPython and stay quiet (a figure) or print the source (LaTeX) otherwise.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["show", "show_math"]


def _ipython():
    """The running IPython shell, or None (no IPython installed, or a plain interpreter)."""
    try:
        from IPython import get_ipython
    except ImportError:
        return None
    return get_ipython()


def show(fig: Figure) -> None:
    """Display ``fig`` inline under Jupyter/IPython; a plain script (the tests) only saves it elsewhere.

    A figure made with the Figure API (never pyplot) shows as ``<Figure size ...>`` text until the
    inline backend is active, and importing pyplot alone does not activate it (the docs' runner
    has no magics), so the ``%matplotlib inline`` magic is run first where the shell has magics.
    """
    ip = _ipython()
    if ip is None:
        return
    from IPython.display import display

    if hasattr(ip, "run_line_magic"):
        ip.run_line_magic("matplotlib", "inline")
    display(fig)


def show_math(tex: str) -> None:
    """Render LaTeX under Jupyter (IPython's ``Math``); a plain run (the tests, the docs' runner) prints it.

    The documentation's runner installs a stand-in ``IPython.display`` with ``display`` only (it
    keeps the printed text as the cell's output), so a missing ``Math`` prints too.
    """
    if _ipython() is None:
        print(tex)
        return
    try:
        from IPython.display import Math, display
    except ImportError:
        print(tex)
        return
    display(Math(tex))
