"""Execute one jupytext percent script cell by cell and record what Jupyter would show.

Usage: ``python run_notebook.py NOTEBOOK.py OUT_DIR``.  Writes ``OUT_DIR/cells.json`` (a list of
``{"kind": "markdown" | "code", "source": str, "stdout": str, "figures": [png names]}``) and the
figures as PNG files next to it.  Run by ``docs/_ext/bondshift_docs.py`` in a fresh subprocess per
notebook (working directory and TMPDIR: a temporary directory), like ``tests/test_notebooks.py``.

What is recorded per code cell, as in a notebook: everything printed, the value of a final bare
expression (its ``repr``), every figure passed to ``IPython.display.display`` (a stand-in module
is installed, so the notebooks' ``show(fig)`` displays rather than skips) and every pyplot figure
left open.  An exception in a cell ends the run with exit code 1 and the cell's number on stderr.
"""

from __future__ import annotations

import ast
import contextlib
import io
import json
import sys
import traceback
import types
from pathlib import Path


def split_cells(text: str) -> list[tuple[str, str]]:
    """The cells of a percent script: ``(kind, source)``, the jupytext header dropped."""
    cells: list[tuple[str, list[str]]] = []
    kind: str | None = None
    lines: list[str] = []
    for line in text.splitlines():
        if line.startswith("# %%"):
            if kind is not None:
                cells.append((kind, lines))
            kind = "markdown" if "[markdown]" in line else "code"
            lines = []
        elif kind is not None:
            lines.append(line)
    if kind is not None:
        cells.append((kind, lines))
    out = []
    for kind, body in cells:
        if kind == "markdown":
            body = [ln[2:] if ln.startswith("# ") else ln.lstrip("#") for ln in body]
        source = "\n".join(body).strip("\n")
        if source.strip():
            out.append((kind, source))
    return out


class _Display:
    """The stand-in for ``IPython.display.display``: figures to PNG files of the current cell."""

    def __init__(self, out_dir: Path):
        self.out_dir = out_dir
        self.figures: list[str] = []
        self.count = 0

    def save(self, fig) -> None:
        self.count += 1
        name = f"figure-{self.count:02d}.png"
        fig.savefig(self.out_dir / name, dpi=min(float(fig.dpi), 100.0))
        self.figures.append(name)

    def __call__(self, *objs, **_kwargs) -> None:
        for obj in objs:
            if hasattr(obj, "savefig"):
                self.save(obj)
            else:
                print(repr(obj))


def install_ipython_stub(display: _Display) -> None:
    shell = types.SimpleNamespace(name="bondshift-docs")
    ipython = types.ModuleType("IPython")
    ipython.version_info = (9, 0, 0)  # matplotlib reads it from sys.modules["IPython"]
    ipython.get_ipython = lambda: shell
    ipy_display = types.ModuleType("IPython.display")
    ipy_display.display = display
    ipython.display = ipy_display
    sys.modules["IPython"] = ipython
    sys.modules["IPython.display"] = ipy_display


def run_code(source: str, namespace: dict, filename: str) -> None:
    tree = ast.parse(source, filename)
    last = None
    if tree.body and isinstance(tree.body[-1], ast.Expr):
        last = ast.Expression(tree.body.pop().value)
    exec(compile(tree, filename, "exec"), namespace)
    if last is not None:
        value = eval(compile(last, filename, "eval"), namespace)
        if value is not None:
            print(repr(value))


def main(argv: list[str]) -> int:
    notebook, out_dir = Path(argv[1]), Path(argv[2])
    out_dir.mkdir(parents=True, exist_ok=True)
    display = _Display(out_dir)
    install_ipython_stub(display)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    namespace: dict = {"__name__": "__main__", "__file__": str(notebook)}
    records = []
    for number, (kind, source) in enumerate(split_cells(notebook.read_text(encoding="utf-8")), start=1):
        record = {"kind": kind, "source": source, "stdout": "", "figures": []}
        if kind == "code":
            display.figures = []
            buffer = io.StringIO()
            try:
                with contextlib.redirect_stdout(buffer):
                    run_code(source, namespace, f"{notebook.name} cell {number}")
                    for num in plt.get_fignums():
                        display.save(plt.figure(num))
                        plt.close(num)
            except BaseException:
                sys.stderr.write(buffer.getvalue()[-2000:])
                sys.stderr.write(f"\n{notebook.name}: cell {number} failed\n")
                traceback.print_exc()
                return 1
            record["stdout"] = buffer.getvalue()
            record["figures"] = list(display.figures)
        records.append(record)
    (out_dir / "cells.json").write_text(json.dumps(records, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
