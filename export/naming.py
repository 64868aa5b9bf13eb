"""C identifiers for exported artefacts (model identifiers, function prefixes)."""

from __future__ import annotations

import re

from .errors import InvalidIdentifierError

__all__ = ["C_KEYWORDS", "c_identifier"]

C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split()
)
"""C99 keywords: sanitised names must not be one of them."""

_MAX_LENGTH = 64


def c_identifier(name: str, what: str = "name") -> str:
    """``name`` sanitised into a C identifier (non-word characters become ``_``, runs collapse).

    Parameters
    ----------
    name
        E.g. a model name ``"seven-speed"`` or a file stem.
    what
        What the name is, for the error message (``"model identifier"``).

    Returns
    -------
    str
        E.g. ``"seven_speed"``.

    Raises
    ------
    InvalidIdentifierError
        When nothing is left, the result starts with a digit, is a C keyword or is longer than
        64 characters.
    """
    out = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", name)).strip("_")
    problem = None
    if not out:
        problem = "has no letter, digit or underscore"
    elif not re.match(r"^[A-Za-z]", out):
        problem = f"sanitises to {out!r}, which does not start with a letter"
    elif out in C_KEYWORDS:
        problem = f"sanitises to the C keyword {out!r}"
    elif len(out) > _MAX_LENGTH:
        problem = f"sanitises to {len(out)} characters (at most {_MAX_LENGTH})"
    if problem:
        raise InvalidIdentifierError(
            f"{what} {name!r} {problem}; choose a name that starts with a letter (e.g. --id my_model)"
        )
    return out
