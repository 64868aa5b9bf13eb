"""Linear modes as python-control ``StateSpace`` systems with named signals.

python-control is an optional extra (``pip install control``); it is imported only when a
conversion is asked for, and its absence raises
:class:`~codegen.errors.MissingDependencyError`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .errors import MissingDependencyError

if TYPE_CHECKING:
    from .functions import ModeFunctions

__all__ = ["import_control", "to_statespace"]


def import_control():
    """The ``control`` module.

    Raises
    ------
    MissingDependencyError
        When python-control is not installed (also an :class:`ImportError`).
    """
    try:
        import control
    except ImportError as exc:
        raise MissingDependencyError(
            f"python-control is needed for StateSpace conversion but cannot be imported ({exc}); "
            "install it with 'pip install control' (or the whole project with its extras)"
        ) from exc
    return control


def to_statespace(functions: ModeFunctions, dt: float | None = None, p=None):
    """The mode as a ``control.StateSpace``, continuous or (with ``dt``) zero-order-hold discrete.

    Parameters
    ----------
    functions
        The functions of a linear mode (:class:`~codegen.functions.ModeFunctions`).
    dt
        Sample time [s]; ``None`` for the continuous system.
    p
        Values of the parameters left symbolic (mapping or vector).

    Returns
    -------
    control.StateSpace
        With ``states``, ``inputs`` and ``outputs`` named as in ``functions`` and the system
        named after the model and mode.

    Raises
    ------
    NotLinearError
        For a nonlinear mode.
    MissingDependencyError
        Without python-control.
    """
    control = import_control()
    mats = functions.continuous(p) if dt is None else functions.discrete(dt, p)
    from .functions import function_prefix

    kw = {} if dt is None else {"dt": float(dt)}
    return control.ss(
        *mats,
        states=list(functions.state_names),
        inputs=list(functions.input_names),
        outputs=list(functions.output_names),
        name=function_prefix(functions.name, functions.mode),
        **kw,
    )
