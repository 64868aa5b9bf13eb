"""Drawing bond graphs, with their causal strokes, as Graphviz DOT.

:func:`to_dot` turns a :class:`~bondgraph.graph.BondGraph` (power directions only) or a
:class:`~bondgraph.causality.CausalGraph` (power directions and causal strokes) into DOT
text, using only the standard library; :func:`render` writes that text to a ``.dot`` file
or renders it to SVG, PNG or PDF with Graphviz.

Drawing scheme
--------------
* One node per element.  One-ports and two-ports are rounded boxes labelled
  ``"<kind>: <name>"`` (``"Se: T"``, ``"I: J1"``, ``"TF: G"``); junctions are circles
  labelled ``"0"`` or ``"1"`` with the junction's name as an external label; a switched
  element (only in an uncausal drawing) lists its modes.  The tooltip of a node (shown
  by SVG viewers) gives its parameter or law.
* One edge per bond, from tail to head (the power direction), labelled with the bond's
  name; the half-arrow (Graphviz ``lvee``) is at the head.
* Causal strokes (only for a :class:`~bondgraph.causality.CausalGraph`) are a bar
  (Graphviz ``tee``) at the end of the bond whose element *receives* the effort
  (:meth:`~bondgraph.causality.CausalGraph.stroke_end`): a stroke at the head is drawn as
  ``arrowhead="teelvee"`` (bar at the node, then the half-arrow), a stroke at the tail as
  ``dir="both", arrowtail="tee", arrowhead="lvee"``.
* Storage in integral causality (a state) has a double border and a second label line
  ``state <symbol>``; storage in derivative causality is drawn with a dashed red border,
  red text and the second line ``derivative causality``.  Bonds whose causality was
  chosen arbitrarily (they close a zero-order loop) are drawn dashed orange.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from .causality import DERIVATIVE, INTEGRAL, CausalGraph
from .elements import GY, TF, C, Element, I, Junction, R, Se, Sf, Switched
from .errors import BondGraphError
from .expressions import expression_to_text
from .graph import Bond, BondGraph

__all__ = [
    "ARBITRARY_STYLE",
    "DERIVATIVE_STYLE",
    "HALF_ARROW",
    "STATE_STYLE",
    "STROKE",
    "DrawingError",
    "draw",
    "render",
    "to_dot",
]

HALF_ARROW = "lvee"
"""Graphviz arrow shape of the half-arrow at the head of a bond."""
STROKE = "tee"
"""Graphviz arrow shape of a causal stroke."""
DERIVATIVE_STYLE = {"color": "red", "fontcolor": "red", "style": "rounded,dashed,bold"}
"""Node attributes of a storage element in derivative causality."""
STATE_STYLE = {"peripheries": "2", "color": "blue"}
"""Node attributes of a storage element in integral causality (a state)."""
ARBITRARY_STYLE = {"color": "orange", "style": "dashed"}
"""Edge attributes of a bond whose causality was chosen arbitrarily."""

_RENDERED = (".svg", ".png", ".pdf")
_TEXT = (".dot", ".gv")
_INSTALL_HINT = "install Graphviz (apt-get install graphviz) or write a .dot file"


class DrawingError(BondGraphError):
    """A bond graph cannot be drawn or rendered (e.g. Graphviz is not installed)."""


def _quote(text: str) -> str:
    """A DOT double-quoted string (newlines become the DOT line break ``\\n``)."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return '"' + escaped.replace("\r\n", "\n").replace("\n", "\\n") + '"'


def _attrs(attrs: dict[str, str]) -> str:
    return ", ".join(f"{k}={_quote(v)}" for k, v in attrs.items())


def _parameter_text(el: Element) -> str:
    """The element's parameter or law, for the tooltip."""
    try:
        if isinstance(el, Se):
            return f"e = {expression_to_text(el.value)}"
        if isinstance(el, Sf):
            return f"f = {expression_to_text(el.value)}"
        if isinstance(el, (I, C)):
            return f"{el.kind} = {expression_to_text(el.parameter)}"
        if isinstance(el, R):
            if el.is_linear:
                return f"R = {expression_to_text(el.parameter)}"
            laws = []
            if el.law is not None:
                laws.append(f"e = {expression_to_text(el.law)}")
            if el.inverse_law is not None:
                laws.append(f"f = {expression_to_text(el.inverse_law)}")
            return "; ".join(laws)
        if isinstance(el, (TF, GY)):
            return f"{'n' if isinstance(el, TF) else 'r'} = {expression_to_text(el.parameter)}"
        if isinstance(el, Switched):
            return "; ".join(f"{m}: {law.kind} {_parameter_text(law)}" for m, law in el.modes.items())
    except Exception:  # a tooltip must never stop a drawing
        return ""
    return ""


def _node(el: Element, cg: CausalGraph | None) -> str:
    attrs: dict[str, str]
    if isinstance(el, Junction):
        attrs = {"label": el.kind, "xlabel": el.name, "shape": "circle", "width": "0.3", "fixedsize": "true"}
    else:
        label = f"{el.kind}: {el.name}"
        attrs = {"label": label, "shape": "box", "style": "rounded"}
        if isinstance(el, Switched):
            attrs["label"] = f"{label}\n({' | '.join(el.modes)})"
            attrs["style"] = "rounded,diagonals"
        if cg is not None and isinstance(el, (I, C)):
            causality = cg.storage_causality.get(el.name)
            if causality == INTEGRAL:
                attrs["label"] = f"{label}\nstate {el.flow_state}"
                attrs.update(STATE_STYLE)
            elif causality == DERIVATIVE:
                attrs["label"] = f"{label}\nderivative causality"
                attrs.update(DERIVATIVE_STYLE)
        if cg is not None and isinstance(el, R) and el.name in cg.resistor_causality:
            attrs["tooltip"] = f"{_parameter_text(el)} ({cg.resistor_causality[el.name]} causality)"
    attrs.setdefault("tooltip", _parameter_text(el) or el.name)
    return f"  {_quote(el.name)} [{_attrs(attrs)}];"


def _edge(b: Bond, cg: CausalGraph | None) -> str:
    attrs = {"label": b.name}
    if cg is None:
        attrs.update({"dir": "forward", "arrowhead": HALF_ARROW})
        attrs["tooltip"] = f"{b.name}: {b.tail} -> {b.head}"
    else:
        if cg.stroke_end(b) == "head":
            attrs.update({"dir": "forward", "arrowhead": STROKE + HALF_ARROW})
        else:
            attrs.update({"dir": "both", "arrowtail": STROKE, "arrowhead": HALF_ARROW})
        attrs["tooltip"] = f"{b.name}: {b.tail} -> {b.head}, effort set by {cg.effort_setter[b.name]}"
        if b.name in cg.arbitrary_bonds:
            attrs.update(ARBITRARY_STYLE)
            attrs["tooltip"] += " (arbitrary causality)"
    return f"  {_quote(b.tail.element)} -> {_quote(b.head.element)} [{_attrs(attrs)}];"


def to_dot(graph: BondGraph | CausalGraph, *, title: str | None = None) -> str:
    """Graphviz DOT text of a bond graph, with causal strokes for a causal graph.

    Parameters
    ----------
    graph
        A :class:`~bondgraph.graph.BondGraph` (power directions only) or a
        :class:`~bondgraph.causality.CausalGraph` (``graph.causality(mode)``), which adds
        the causal strokes and marks states and derivative-causality storage.
    title
        Title drawn above the graph; default: the graph's name (with ``"causality"`` for a
        causal graph).

    Returns
    -------
    str
        A ``digraph`` in DOT syntax; the drawing scheme is described in
        :mod:`bondgraph.drawing`.

    Raises
    ------
    DrawingError
        If ``graph`` is neither a bond graph nor a causal graph.

    Examples
    --------
    >>> from bondgraph.library import two_inertias_geared
    >>> dot = to_dot(two_inertias_geared().causality())
    >>> dot.startswith("digraph")
    True
    """
    if isinstance(graph, CausalGraph):
        cg: CausalGraph | None = graph
        bg = graph.graph
        default_title = f"{bg.name} (causality)"
    elif isinstance(graph, BondGraph):
        cg, bg = None, graph
        default_title = bg.name
    else:
        raise DrawingError(
            f"to_dot expects a BondGraph or a CausalGraph (graph.causality()), found {type(graph).__name__}"
        )
    graph_attrs = {
        "rankdir": "LR",
        "label": title if title is not None else default_title,
        "labelloc": "t",
        "fontname": "Helvetica",
        "forcelabels": "true",
    }
    lines = [
        f"digraph {_quote(bg.name)} {{",
        "  // bondshift bond graph: edges point in the power direction (half-arrow 'lvee' at the head);",
        "  // a causal stroke ('tee') marks the end that receives the effort; double border: state;",
        "  // dashed red border: storage in derivative causality; dashed orange bond: arbitrary causality.",
        f"  graph [{_attrs(graph_attrs)}];",
        f"  node [{_attrs({'fontname': 'Helvetica', 'fontsize': '12'})}];",
        f"  edge [{_attrs({'fontname': 'Helvetica', 'fontsize': '9', 'arrowsize': '1.2'})}];",
    ]
    lines.extend(_node(el, cg) for el in bg.elements.values())
    lines.extend(_edge(b, cg) for b in bg.bonds)
    if bg.ports:
        for pname, ref in bg.ports.items():
            port_id = f"port:{pname}"
            lines.append(
                f"  {_quote(port_id)} [{_attrs({'label': pname, 'shape': 'plaintext', 'fontcolor': 'gray40'})}];"
            )
            lines.append(
                f"  {_quote(port_id)} -> {_quote(ref.element)} "
                f"[{_attrs({'style': 'dotted', 'arrowhead': 'none', 'color': 'gray40'})}];"
            )
    lines.append("}")
    return "\n".join(lines) + "\n"


def render(dot_text: str, path: str | os.PathLike) -> Path:
    """Write DOT text to ``path``: as is for ``.dot``/``.gv``, rendered for ``.svg``/``.png``/``.pdf``.

    Rendering uses the Graphviz ``dot`` program if it is on ``PATH``, else the Python
    ``graphviz`` package (which needs the same program).

    Parameters
    ----------
    dot_text
        DOT text, e.g. from :func:`to_dot`.
    path
        Destination file; its suffix selects the output.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    DrawingError
        For an unknown suffix, when Graphviz is not available, or when it fails.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in _TEXT:
        path.write_text(dot_text, encoding="utf-8")
        return path
    if suffix not in _RENDERED:
        raise DrawingError(
            f"cannot draw to {str(path)!r}: unknown suffix {path.suffix!r}; use one of "
            f"{', '.join(_TEXT + _RENDERED)}"
        )
    fmt = suffix[1:]
    exe = shutil.which("dot")
    if exe is not None:
        try:
            proc = subprocess.run(
                [exe, f"-T{fmt}", "-o", str(path)], input=dot_text.encode("utf-8"), capture_output=True, timeout=120
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise DrawingError(f"cannot render {str(path)!r} with Graphviz 'dot': {exc}") from None
        if proc.returncode != 0:
            stderr = proc.stderr.decode("utf-8", "replace").strip()
            raise DrawingError(f"Graphviz 'dot' failed to render {str(path)!r}: {stderr}")
        return path
    data = _render_with_package(dot_text, fmt, path)
    if data is None:
        raise DrawingError(f"cannot render {str(path)!r}: the Graphviz program 'dot' was not found; {_INSTALL_HINT}")
    path.write_bytes(data)
    return path


def _render_with_package(dot_text: str, fmt: str, path: Path) -> bytes | None:
    """Render with the ``graphviz`` Python package; ``None`` if it or its binary is missing."""
    try:
        import graphviz
    except ImportError:
        return None
    try:
        return graphviz.Source(dot_text).pipe(format=fmt)
    except graphviz.ExecutableNotFound:
        return None
    except graphviz.CalledProcessError as exc:
        stderr = exc.stderr.decode("utf-8", "replace").strip() if exc.stderr else str(exc)
        raise DrawingError(f"Graphviz failed to render {str(path)!r}: {stderr}") from None


def draw(graph: BondGraph | CausalGraph, path: str | os.PathLike, *, title: str | None = None) -> Path:
    """Draw ``graph`` to ``path``: ``render(to_dot(graph, title=title), path)``.

    Parameters
    ----------
    graph
        A bond graph or a causal graph (see :func:`to_dot`).
    path
        ``.dot``, ``.gv``, ``.svg``, ``.png`` or ``.pdf`` file.
    title
        Title of the drawing (see :func:`to_dot`).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    DrawingError
        See :func:`to_dot` and :func:`render`.
    """
    return render(to_dot(graph, title=title), path)
