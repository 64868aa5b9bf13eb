"""Out of Python: derived models as FMI 2.0 FMUs, MATLAB .mat files and callable C.

>>> from gearbox_models.gearboxes import load_gearbox
>>> from export import gearbox_target, export_fmu
>>> target = gearbox_target(load_gearbox("seven-speed"), ["Cl2"])   # the 3 -> 4 speed phase
>>> export_fmu(target, "speed_phase.fmu")                            # doctest: +SKIP

See ``docs/export.md`` for what the artefacts cover.
"""

from .c_api import export_c
from .errors import (
    ExportError,
    InvalidIdentifierError,
    ModeNotDerivableError,
    NotLinearModeError,
    TargetExistsError,
    UnboundParameterError,
)
from .fmu import export_fmu
from .matfile import export_mat
from .naming import c_identifier
from .target import ExportTarget, default_outputs, export_target, gearbox_target

__all__ = [
    "ExportError",
    "ExportTarget",
    "InvalidIdentifierError",
    "ModeNotDerivableError",
    "NotLinearModeError",
    "TargetExistsError",
    "UnboundParameterError",
    "c_identifier",
    "default_outputs",
    "export_c",
    "export_fmu",
    "export_mat",
    "export_target",
    "gearbox_target",
]
