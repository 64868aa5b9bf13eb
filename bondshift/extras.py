"""Optional dependencies (the extras of pyproject.toml) and the one-line error when one is missing.

Deriving, simulating and controlling need none of the extras; a command that needs one calls
:func:`require_extra` before it imports anything heavy::

    require_extra("sweep", "bondshift sweep")
    # MissingExtraError: bondshift sweep needs the 'sweep' extra: pip install 'bondshift[sweep]'
    #                    (missing: dask)
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence

__all__ = ["EXTRAS", "MissingExtraError", "missing_modules", "require_extra"]

EXTRAS: dict[str, tuple[str, ...]] = {
    "sweep": ("dask", "distributed", "pyarrow", "pandas"),
    "notebooks": ("jupytext", "nbclient", "ipykernel"),
    "export": ("fmpy",),
}
"""Extra name -> the import names it provides (as declared in pyproject.toml)."""


class MissingExtraError(ImportError):
    """A command needs an optional dependency that is not installed (one line naming the extra to install)."""


def missing_modules(modules: Sequence[str]) -> list[str]:
    """The names of ``modules`` that cannot be imported.

    A module counts as missing when it is not installed, when ``sys.modules`` holds ``None`` for it
    (how tests simulate an uninstalled package) or when importing it raises ``ImportError``.
    """
    missing = []
    for name in modules:
        try:
            found = importlib.util.find_spec(name) is not None
            if found:
                importlib.import_module(name)
        except (ImportError, ValueError):  # ValueError: sys.modules[name] is None
            found = False
        if not found:
            missing.append(name)
    return missing


def require_extra(extra: str, command: str, modules: Sequence[str] | None = None) -> None:
    """Raise :class:`MissingExtraError` when a module of ``extra`` is not importable.

    Parameters
    ----------
    extra
        A key of :data:`EXTRAS`.
    command
        What needs it, as the user typed it (e.g. ``"bondshift sweep"``).
    modules
        The modules this use needs (default: all of the extra's), e.g. a serial sweep needs
        pandas and pyarrow but not dask.

    Raises
    ------
    KeyError
        For an unknown extra (a programming error).
    MissingExtraError
        ``"<command> needs the '<extra>' extra: pip install 'bondshift[<extra>]' (missing: ...)"``.
    """
    wanted = EXTRAS[extra] if modules is None else tuple(modules)
    missing = missing_modules(wanted)
    if missing:
        raise MissingExtraError(f"{command} needs the '{extra}' extra: pip install 'bondshift[{extra}]' "
                                f"(missing: {', '.join(missing)})")
