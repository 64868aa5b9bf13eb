"""The models the command line knows by name."""

from __future__ import annotations

from bondgraph import BondGraph
from bondgraph.library import EXAMPLES


class UnknownModelError(KeyError, ValueError):
    """A model name that is not registered."""

    def __str__(self) -> str:
        return str(self.args[0])


def available_models() -> dict[str, str]:
    """Name -> one-line description of every model ``derive`` can load."""
    out = {}
    for name, factory in _registry().items():
        out[name] = (factory.__doc__ or "").strip().splitlines()[0]
    return out


def _registry():
    from gearbox_models.registry import MODELS

    return {**EXAMPLES, **MODELS}


def custom_report(name: str):
    """The model's own report function, if it has one (e.g. the 7-speed gearbox)."""
    from gearbox_models.registry import REPORTS

    return REPORTS.get(name)


def gearbox_for(name: str):
    """The :class:`~gearbox_models.gearbox.Gearbox` that ``name`` means (a library name or a
    gearbox file), or ``None`` when it names another model."""
    from gearbox_models.gearbox_file import is_gearbox_file
    from gearbox_models.gearboxes import GEARBOXES, load_gearbox

    if name in GEARBOXES or is_gearbox_file(name):
        return load_gearbox(name)
    return None


def load_model(name: str) -> BondGraph:
    """Build the bond graph registered as ``name``, or load it from a .json/.yaml bond-graph file
    or a .toml/.yaml gearbox file."""
    from pathlib import Path

    from gearbox_models.gearbox_file import is_gearbox_file

    if is_gearbox_file(name):
        return gearbox_for(name).bond_graph()
    if Path(name).suffix.lower() in (".json", ".yaml", ".yml"):
        from bondgraph.io import load

        return load(name)
    reg = _registry()
    if name not in reg:
        raise UnknownModelError(
            f"unknown model {name!r}; choose one of {', '.join(sorted(reg))}, or give a .json/.yaml bond-graph file"
        )
    return reg[name]()


def parse_mode(items: list[str] | None) -> dict[str, str]:
    """``["Cl2=locked", "A=locked,B"]`` -> ``{"Cl2": "locked", "A": "locked", "B": "locked"}``.

    Items may hold several comma-separated entries; a bare name means locked.
    """
    out = {}
    for item in (part for entry in items or [] for part in entry.split(",") if part.strip()):
        name, sep, mode = item.partition("=")
        if not name:
            raise ValueError(f"--mode {item!r}: expected ELEMENT=MODE, e.g. --mode Cl2=locked")
        out[name.strip()] = mode.strip() if sep else "locked"
    return out
