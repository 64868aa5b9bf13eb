"""The library of gearboxes by name, and :func:`load_gearbox` for a name or a gearbox file.

======================  =================================================================
name                    gearbox
======================  =================================================================
``seven-speed``         the thesis' 7-speed (simple set + Ravigneaux, 4 clutches, 2 brakes)
``zf-8hp70``            the ZF 8HP70 (4 simple sets, 3 clutches, 2 brakes)
======================  =================================================================

Each library gearbox lives in its own module (:mod:`gearbox_models.seven_speed`,
:mod:`gearbox_models.zf_8hp70`), the only places that name its elements and members.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache, lru_cache
from pathlib import Path

from .gearbox import Gearbox

__all__ = ["DEFAULT_GEARBOX_NAME", "GEARBOXES", "UnknownGearboxError", "as_gearbox", "gearbox_names", "load_gearbox"]

DEFAULT_GEARBOX_NAME = "seven-speed"
"""The gearbox every command uses unless told otherwise (the thesis')."""


def _seven_speed() -> Gearbox:
    """The thesis' 7-speed with its default parameters."""
    from .seven_speed import seven_speed_gearbox

    return seven_speed_gearbox()


def _zf_8hp70() -> Gearbox:
    """The ZF 8HP70 with its tooth counts and estimated inertias."""
    from .zf_8hp70 import zf_8hp70

    return zf_8hp70()


GEARBOXES: dict[str, Callable[[], Gearbox]] = {"seven-speed": _seven_speed, "zf-8hp70": _zf_8hp70}
"""Library name -> factory of the numeric gearbox."""


class UnknownGearboxError(ValueError):
    """Neither a library gearbox nor a gearbox file."""


def gearbox_names() -> tuple[str, ...]:
    """The library's gearbox names."""
    return tuple(GEARBOXES)


def load_gearbox(name_or_file: str | Path | Gearbox | None = None) -> Gearbox:
    """The library gearbox ``name``, or the gearbox described in a ``.toml``/``.yaml`` file.

    ``None`` gives the default (:data:`DEFAULT_GEARBOX_NAME`); a :class:`Gearbox` is returned as it is.

    Raises
    ------
    UnknownGearboxError
        For a name that is neither.
    ~gearbox_models.gearbox_file.GearboxFileError
        For a file that cannot be read.
    """
    if isinstance(name_or_file, Gearbox):
        return name_or_file
    name = DEFAULT_GEARBOX_NAME if name_or_file is None else str(name_or_file)
    if name in GEARBOXES:
        return _cached(name)
    if Path(name).suffix.lower() in (".toml", ".yaml", ".yml"):
        from .gearbox_file import load_gearbox_file

        return load_gearbox_file(name)
    raise UnknownGearboxError(f"unknown gearbox {name!r}; choose one of {', '.join(GEARBOXES)} or give a gearbox "
                              "file (.toml or .yaml)")


@cache
def _cached(name: str) -> Gearbox:
    return GEARBOXES[name]()


def as_gearbox(value: object = None) -> Gearbox:
    """A :class:`Gearbox` from ``value``: ``None`` (the default gearbox), a gearbox, a library name
    or file, or a :class:`~gearbox_models.parameters.GearboxParameters` (the thesis' 7-speed with
    those numbers, as the parameters of the powertrain used to give it).

    Raises
    ------
    TypeError
        For anything else.
    """
    from .parameters import GearboxParameters

    if value is None or isinstance(value, (str, Path, Gearbox)):
        return load_gearbox(value)
    if isinstance(value, GearboxParameters):
        return _seven_speed_with(value)
    raise TypeError(f"expected a Gearbox, a gearbox name or file, or GearboxParameters, found {type(value).__name__}")


@lru_cache(maxsize=64)
def _seven_speed_with(params) -> Gearbox:
    from .seven_speed import seven_speed_gearbox

    return seven_speed_gearbox(params)
