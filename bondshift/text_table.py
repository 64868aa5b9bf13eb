"""One table renderer for the experiments' and commands' tables: Markdown, or columns padded to their width."""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["text_table"]


def text_table(head: Sequence[str], body: Sequence[Sequence[str]], *, markdown: bool = False,
               align: str = "right") -> str:
    """``head`` and the rows of ``body`` (cells already formatted) as one string.

    Parameters
    ----------
    markdown
        A Markdown table (``| a | b |`` with a ``|---|`` rule); else plain columns two spaces apart, each as
        wide as its widest cell.
    align
        ``"right"`` or ``"left"``: how a plain column pads its cells.

    Raises
    ------
    ValueError
        For another ``align``, or a row with another number of cells than ``head``.
    """
    if align not in ("right", "left"):
        raise ValueError(f"align must be 'right' or 'left', found {align!r}")
    bad = [i for i, row in enumerate(body) if len(row) != len(head)]
    if bad:
        raise ValueError(f"table rows {bad} have another number of cells than the {len(head)} columns of the head")
    if markdown:
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|",
                          *("| " + " | ".join(row) + " |" for row in body)])
    widths = [max([len(h), *(len(row[i]) for row in body)]) for i, h in enumerate(head)]

    def line(cells):
        return "  ".join(c.rjust(w) if align == "right" else c.ljust(w) for c, w in zip(cells, widths, strict=True))

    return "\n".join([line(head), *(line(row) for row in body)])
