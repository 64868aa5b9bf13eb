"""A linear mode as a MATLAB 5 ``.mat`` file (MATLAB, Octave, Simulink's State-Space block).

Variables written (:func:`export_mat`): ``A``, ``B``, ``C``, ``D`` (continuous time, states and
inputs in SI units), with ``dt`` given also ``Ad``, ``Bd`` (zero-order hold) and ``dt`` [s];
``state_names``, ``input_names``, ``output_names``, ``parameter_names`` (cell arrays of char),
``state_units``, ``input_units``, ``output_units`` (``''`` where unknown), ``parameter_values``,
``model``, ``mode`` and ``description`` (char).  ``x0`` / ``u0`` are zero vectors of the right
size.  In MATLAB: ``s = load('mode.mat'); sys = ss(s.A, s.B, s.C, s.D, 'StateName', s.state_names)``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from codegen.files import atomic_output

from .atomic import check_target
from .errors import ExportError, NotLinearModeError
from .target import ExportTarget

__all__ = ["export_mat", "mat_contents"]


def _cell(names) -> np.ndarray:
    out = np.empty((len(names), 1), dtype=object)
    for i, n in enumerate(names):
        out[i, 0] = str(n)
    return out


def mat_contents(target: ExportTarget, dt: float | None = None) -> dict[str, object]:
    """The variables of the ``.mat`` file (see the module docstring).

    Raises
    ------
    NotLinearModeError
        When the dynamics or the outputs are not affine in ``x`` and ``u``.
    ExportError
        For a sample time that is not positive.
    """
    fns = target.functions
    if not fns.is_linear:
        raise NotLinearModeError(
            f"mode {dict(target.mode)} of {target.name!r} is not linear in x and u, so it has no (A, B, C, D); "
            "export it as an FMU or as C instead (bondshift export fmu|c)"
        )
    p = target.parameter_vector
    A, B, C, D = fns.continuous(p)
    out: dict[str, object] = {"A": A, "B": B, "C": C, "D": D}
    if dt is not None:
        if not dt > 0:
            raise ExportError(f"dt={dt}: the sample time must be positive [s]")
        Ad, Bd, _, _ = fns.discrete(dt, p)
        out.update({"Ad": Ad, "Bd": Bd, "dt": float(dt)})
    out.update({
        "state_names": _cell(fns.state_names), "input_names": _cell(fns.input_names),
        "output_names": _cell(fns.output_names), "parameter_names": _cell(fns.parameter_names),
        "state_units": _cell([target.unit(n) or "" for n in fns.state_names]),
        "input_units": _cell([target.unit(n) or "" for n in fns.input_names]),
        "output_units": _cell([target.unit(n) or "" for n in fns.output_names]),
        "parameter_values": np.array(p, dtype=float).reshape(-1, 1),
        "x0": np.zeros((fns.n_states, 1)), "u0": np.zeros((fns.n_inputs, 1)),
        "model": target.name, "mode": ", ".join(f"{k}={v}" for k, v in target.mode.items()),
        "description": target.description,
    })
    return out


def export_mat(target: ExportTarget, path: str | os.PathLike, *, dt: float | None = None,
               force: bool = False) -> Path:
    """Write the linear mode ``target`` to the ``.mat`` file ``path`` (atomically).

    Parameters
    ----------
    target
        A linear mode (:func:`export.export_target`, :func:`export.gearbox_target`).
    path
        The file; it must end in ``.mat``.
    dt
        Also write the zero-order-hold discretisation at this sample time [s].
    force
        Replace an existing file.

    Raises
    ------
    TargetExistsError, NotLinearModeError, ExportError
        An existing file without ``force``, a nonlinear mode, a bad name or sample time.
    """
    from scipy.io import savemat

    path = Path(path)
    if path.suffix.lower() != ".mat":
        raise ExportError(f"{path}: a MATLAB file name ends in .mat")
    check_target(path, force)
    contents = mat_contents(target, dt)
    with atomic_output(path) as tmp:
        savemat(str(tmp), contents, format="5", do_compression=True, oned_as="column")
    return path
