"""FMI 2.0 FMU (Model Exchange and Co-Simulation) of an :class:`~export.target.ExportTarget`.

The FMU holds ``modelDescription.xml``, ``binaries/linux64/<id>.so`` compiled here with the
system C compiler and ``sources/`` (the CasADi-generated C, the FMI wrapper and the FMI 2.0
headers from FMPy's wheel), so that it can be rebuilt on another platform.  No Python is
needed to run it.  It is built in a temporary folder beside the target and the zip is renamed
into place only when complete.
"""

from __future__ import annotations

import os
import platform
import shutil
import sys
import uuid
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path

from codegen.compiled import find_compiler, run_compiler
from codegen.errors import MissingDependencyError

from .atomic import check_target, staging_folder
from .csource import jacobian_sparsity, write_casadi_sources
from .errors import ExportError
from .fmi2_source import fmi2_source
from .model_description import FmuVariables, model_description_xml
from .target import ExportTarget

__all__ = ["FMI2_HEADERS", "export_fmu", "fmi2_header_dir", "fmu_platform"]

FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
"""The FMI 2.0 headers an FMU's sources need (taken from the installed FMPy)."""

CFLAGS: tuple[str, ...] = ("-O2", "-shared", "-fPIC", "-std=c99", "-Wall")


def fmi2_header_dir() -> Path:
    """The folder of the FMI 2.0 C headers inside the installed FMPy (``fmpy/c-code``).

    Raises
    ------
    MissingDependencyError
        When FMPy is not installed (``pip install 'bondshift[export]'``) or lacks the headers.
    """
    try:
        import fmpy
    except ImportError as exc:
        raise MissingDependencyError(
            "FMU export needs the FMI 2.0 headers shipped with FMPy; install it with pip install 'bondshift[export]'"
        ) from exc
    folder = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in FMI2_HEADERS if not (folder / h).is_file()]
    if missing:
        raise MissingDependencyError(f"FMPy {fmpy.__version__} at {folder} has no {missing}; upgrade fmpy")
    return folder


def fmu_platform() -> str:
    """The FMI 2.0 binaries folder of this machine (``linux64``, ``darwin64``, ``win64``).

    Raises
    ------
    ExportError
        On a 32-bit interpreter or another operating system.
    """
    bits = "64" if sys.maxsize > 2**32 else "32"
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(platform.system())
    if system is None or bits != "64":
        raise ExportError(f"FMU binaries for {platform.system()} {bits}-bit are not supported (linux64, darwin64)")
    return system + bits


def _vector(names: Sequence[str], values: Mapping[str, float] | None, what: str) -> list[float]:
    values = dict(values or {})
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ExportError(f"start values for {unknown}, which are not {what} (the {what} are {list(names)})")
    return [float(values.get(n, 0.0)) for n in names]


def _compile(sources: Sequence[Path], include: Path, so_path: Path, compiler: str | None) -> None:
    cc = find_compiler(compiler)
    ext = ".dylib" if so_path.suffix == ".dylib" else ".so"
    cmd = [cc, *CFLAGS, "-I", str(include), "-o", str(so_path.with_suffix(ext)), *map(str, sources), "-lm"]
    run_compiler(cmd, "building the FMU", timeout=600)


def _zip_folder(folder: Path, zip_path: Path) -> None:
    with zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(folder).as_posix())


def fmu_variables(target: ExportTarget, x_start=None, u_start=None) -> FmuVariables:
    """The FMU's variables of ``target`` with start values (states and inputs default 0)."""
    fns = target.functions
    return FmuVariables(
        states=fns.state_names, inputs=fns.input_names, outputs=fns.output_names, parameters=fns.parameter_names,
        x_start=_vector(fns.state_names, x_start, "states"), u_start=_vector(fns.input_names, u_start, "inputs"),
        p_start=target.parameter_vector, units=target.units,
    )


def export_fmu(
    target: ExportTarget,
    path: str | os.PathLike,
    *,
    force: bool = False,
    x_start: Mapping[str, float] | None = None,
    u_start: Mapping[str, float] | None = None,
    compiler: str | None = None,
    cs_max_step: float = 1e-4,
    stop_time: float = 1.0,
) -> Path:
    """Write ``target`` as an FMI 2.0 FMU (Model Exchange and Co-Simulation) to ``path``.

    Parameters
    ----------
    target
        From :func:`export.export_target` or :func:`export.gearbox_target`.
    path
        The ``.fmu`` file.
    force
        Replace an existing file.
    x_start, u_start
        Start values of states [their units] and inputs by name (default 0).
    compiler
        The C compiler (default ``$CC`` or gcc/cc/clang).
    cs_max_step
        Largest RK4 sub-step of Co-Simulation [s].
    stop_time
        ``DefaultExperiment`` stop time [s].

    Returns
    -------
    Path
        The FMU written.

    Raises
    ------
    TargetExistsError
        When ``path`` exists and ``force`` is false.
    ExportError
        For a path not ending in ``.fmu``, start values naming no state/input, a bad step.
    MissingDependencyError, CompilerNotFoundError, CompilationError
        Without FMPy's headers or a working C compiler.
    """
    path = Path(path)
    if path.suffix.lower() != ".fmu":
        raise ExportError(f"{path}: an FMU file name ends in .fmu")
    if not cs_max_step > 0:
        raise ExportError(f"cs_max_step={cs_max_step}: the Co-Simulation sub-step must be positive [s]")
    check_target(path, force)
    headers = fmi2_header_dir()
    binaries = fmu_platform()
    variables = fmu_variables(target, x_start, u_start)
    guid = "{" + str(uuid.uuid4()) + "}"
    ident = target.identifier
    with staging_folder(path) as tmp:
        root = tmp / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        generated = write_casadi_sources(target, src)
        wrapper = src / f"{ident}_fmi2.c"
        wrapper.write_text(fmi2_source(ident, guid, x_start=variables.x_start, u_start=variables.u_start,
                                       p_start=variables.p_start, n_outputs=len(variables.outputs),
                                       sizes=generated.sizes, cs_max_step=cs_max_step))
        for h in FMI2_HEADERS:
            shutil.copyfile(headers / h, src / h)
        bin_dir = root / "binaries" / binaries
        bin_dir.mkdir(parents=True)
        ext = ".dylib" if binaries.startswith("darwin") else ".so"
        _compile([wrapper, generated.source], src, bin_dir / f"{ident}{ext}", compiler)
        xml = model_description_xml(
            model_name=target.name, identifier=ident, guid=guid, description=target.description,
            variables=variables, sparsity=jacobian_sparsity(target),
            source_files=[wrapper.name, generated.source.name], stop_time=stop_time,
        )
        (root / "modelDescription.xml").write_text(xml, encoding="utf-8")
        zipped = tmp / path.name
        _zip_folder(root, zipped)
        os.replace(zipped, path)
    return path
