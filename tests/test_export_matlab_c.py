"""MATLAB/Simulink hand-off (issue 16, item 2): .mat files of linear modes and callable C with a header."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from scipy.io import loadmat

from bondgraph import J1, Builder, I, R, Se
from bondshift.models import load_model
from export import NotLinearModeError, TargetExistsError, export_target, gearbox_target
from export.c_api import export_c
from export.matfile import export_mat
from gearbox_models.gearboxes import load_gearbox
from tests.cli_helpers import run_main

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="the C test harness needs gcc on the PATH")


@pytest.fixture(scope="module")
def speed_phase():
    return gearbox_target(load_gearbox("seven-speed"), ["Cl2"])


def _names(cell) -> list[str]:
    return [str(np.ravel(c)[0]) for c in np.ravel(cell)]


def test_mat_file_holds_the_derived_matrices_and_names(speed_phase, tmp_path):
    path = export_mat(speed_phase, tmp_path / "speed_phase.mat", dt=0.01)
    m = loadmat(path)
    A, B, _, _ = speed_phase.model.state_space().numeric()  # from the sympy derivation, not from CasADi
    np.testing.assert_allclose(m["A"], A, atol=1e-12)
    np.testing.assert_allclose(m["B"], B, rtol=1e-12)
    Ad, Bd, _, _ = speed_phase.functions.discrete(0.01)
    np.testing.assert_allclose(m["Ad"], Ad, rtol=1e-12)
    np.testing.assert_allclose(m["Bd"], Bd, rtol=1e-12)
    assert m["dt"].item() == 0.01
    assert _names(m["state_names"]) == ["w_R3", "w_C2"]
    assert _names(m["input_names"]) == list(speed_phase.functions.input_names)
    assert "e(Cl2)" in _names(m["output_names"])
    assert _names(m["state_units"]) == ["rad/s", "rad/s"]
    assert m["C"].shape == (speed_phase.functions.n_outputs, 2)
    assert "Cl2=locked" in str(m["mode"])


def test_mat_file_of_a_parametrised_model_uses_the_start_values(tmp_path):
    starts = {"I_m": 2.0, "C_k": 0.01, "R_d": 0.5}
    target = export_target(load_model("mass-spring-damper"), parameters=starts)
    m = loadmat(export_mat(target, tmp_path / "msd.mat"))
    A, B, _, _ = target.model.state_space().numeric(starts)
    np.testing.assert_allclose(m["A"], A, rtol=1e-12)
    np.testing.assert_allclose(m["B"], B, rtol=1e-12)
    assert "Ad" not in m and _names(m["parameter_names"]) == ["C_k", "I_m", "R_d"]
    np.testing.assert_allclose(m["parameter_values"].ravel(), [0.01, 2.0, 0.5])


def test_mat_of_a_nonlinear_mode_is_refused(tmp_path):
    b = Builder("cubic-drag")
    b.add(Se("F", effort="e_F", signals=["e_F"]), I("m", inertia=2.0, state="v"), R("drag", law="0.3*f**3"), J1("v1"))
    b.bond("F", "v1")
    b.bond("v1", "m")
    b.bond("v1", "drag")
    target = export_target(b.build())
    with pytest.raises(NotLinearModeError, match=r"not linear in x and u.*bondshift export fmu\|c"):
        export_mat(target, tmp_path / "drag.mat")
    assert list(tmp_path.iterdir()) == []


def test_existing_mat_needs_force(speed_phase, tmp_path):
    path = tmp_path / "a.mat"
    path.write_bytes(b"x")
    with pytest.raises(TargetExistsError, match="pass --force"):
        export_mat(speed_phase, path)
    export_mat(speed_phase, path, force=True)
    assert "A" in loadmat(path)


HARNESS = r"""
#include <stdio.h>
#include "{id}.h"
int main(void) {{
    double x[DIM_X] = {{{x}}}, u[DIM_U] = {{{u}}};
    double xdot[DIM_X], y[DIM_Y], J[(DIM_X + DIM_Y) * (DIM_X + DIM_U)];
    const double *p = {p};
    if ({id}_xdot(x, u, p, xdot) || {id}_y(x, u, p, y) || {id}_jac(x, u, p, J)) return 1;
    for (int i = 0; i < {UP}_NX; i++) printf("%.17g\n", xdot[i]);
    for (int i = 0; i < {UP}_NY; i++) printf("%.17g\n", y[i]);
    for (int i = 0; i < ({UP}_NX + {UP}_NY) * ({UP}_NX + {UP}_NU); i++) printf("%.17g\n", J[i]);
    printf("%s %s\n", {id}_state_names[0], {id}_output_names[{UP}_NY - 1]);
    return 0;
}}
"""


def _run_harness(target, folder, x, u):
    ident, up = target.identifier, target.identifier.upper()
    fns = target.functions
    def numbers(values):
        return ", ".join(repr(float(v)) for v in values) or "0"

    src = HARNESS.format(id=ident, UP=up, x=numbers(x), u=numbers(u),
                         p=f"{ident}_parameter_start" if fns.n_parameters else "NULL")
    src = src.replace("DIM_X", f"{up}_NX").replace("DIM_U", f"({up}_NU > 0 ? {up}_NU : 1)")
    src = src.replace("DIM_Y", f"{up}_NY")
    (folder / "main.c").write_text(src)
    exe = folder / "harness"
    cmd = ["gcc", "-std=c99", "-O2", "-Wall", "-Werror=implicit-function-declaration", "-o", str(exe),
           str(folder / "main.c"), str(folder / f"{ident}.c"), str(folder / f"{ident}_casadi.c"), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()
    return np.array([float(v) for v in lines[:-1]]), lines[-1]


@needs_gcc
@pytest.mark.parametrize("which", ["speed_phase", "msd"])
def test_c_harness_matches_python(speed_phase, tmp_path, which):
    if which == "speed_phase":
        target = speed_phase
    else:
        target = export_target(load_model("mass-spring-damper"), parameters={"I_m": 2.0, "C_k": 0.01, "R_d": 0.5})
    fns = target.functions
    rng = np.random.default_rng(7)
    x = rng.uniform(-300, 300, fns.n_states)
    u = rng.uniform(-400, 400, fns.n_inputs)
    folder = export_c(target, tmp_path / "c")
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        f"{target.identifier}{s}" for s in (".c", ".h", "_casadi.c", "_casadi.h"))
    got, names = _run_harness(target, folder, x, u)
    p = target.parameter_vector
    args = [x, u] + ([p] if fns.n_parameters else [])
    xdot = np.array(fns.dynamics(*args)).ravel()
    y = np.array(fns.outputs(*args)).ravel()
    A, B, C, D = fns.continuous(p)  # both modes are linear: the Jacobian is (A, B; C, D)
    J = np.block([[A, B], [C, D]])
    expected = np.concatenate([xdot, y, J.ravel(order="F")])
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)
    assert names == f"{fns.state_names[0]} {fns.output_names[-1]}"


def test_existing_c_folder_needs_force(speed_phase, tmp_path):
    folder = tmp_path / "c"
    folder.mkdir()
    export_c(speed_phase, folder)  # an empty folder is fine
    with pytest.raises(TargetExistsError, match="exists and is not empty; pass --force"):
        export_c(speed_phase, folder)
    (folder / "extra.txt").write_text("replaced by --force")
    export_c(speed_phase, folder, force=True)
    assert not (folder / "extra.txt").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["c"]  # no staging folder left


def test_cli_mat_and_c(capsys, tmp_path):
    code, out, err = run_main(capsys, "export", "mat", "seven-speed", "--mode", "Cl2", "--dt", "0.005",
                              "-o", str(tmp_path / "sp.mat"))
    assert code == 0, err
    assert loadmat(tmp_path / "sp.mat")["dt"].item() == 0.005
    code, out, err = run_main(capsys, "export", "c", "seven-speed", "--mode", "Cl2", "-o", str(tmp_path / "tcu"),
                              "--id", "speed_phase")
    assert code == 0, err
    assert "speed_phase_xdot" in out and (tmp_path / "tcu" / "speed_phase.h").is_file()
    code, _, err = run_main(capsys, "export", "c", "seven-speed", "--mode", "Cl2", "-o", str(tmp_path / "tcu"))
    assert code == 2 and "not empty; pass --force" in err


@pytest.mark.parametrize("command", ["fmu", "mat", "c", "controller"])
def test_export_help_is_plain_text(capsys, command):
    code, out, _ = run_main(capsys, "export", command, "--help")
    assert code == 0 and "Usage:" in out and "Example" in out and "``" not in out
