"""FMU export (issue 16, item 1): validated and simulated with FMPy against bondshift's own linear mode."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from scipy.linalg import expm

fmpy = pytest.importorskip("fmpy", reason="FMU tests need FMPy (pip install 'bondshift[export]')")
from fmpy.validation import validate_fmu  # noqa: E402

from bondshift.models import load_model  # noqa: E402
from codegen.errors import OutputSpecError  # noqa: E402
from export import (  # noqa: E402
    InvalidIdentifierError,
    ModeNotDerivableError,
    TargetExistsError,
    UnboundParameterError,
    c_identifier,
    export_fmu,
    export_target,
    gearbox_target,
)
from gearbox_models.gearboxes import load_gearbox  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

# the 3 -> 4 speed phase: Cl2 locked, oncoming Cl3 slipping with its torque, engine torque in, load out
INPUTS = {"tau_in": 250.0, "tau_Cl3": 180.0, "tau_out": 320.0, "tau_Br1": -15.0}
X0 = {"w_R3": 260.0, "w_C2": 140.0}
STOP = 0.4


def _exact_states(A, B, x0, u, times):
    """x(t) of dx/dt = A x + B u with u constant: the matrix exponential of the augmented system."""
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A
    aug[:n, n] = B @ u
    z0 = np.append(x0, 1.0)
    return np.array([(expm(aug * t) @ z0)[:n] for t in times])


@pytest.fixture(scope="module")
def speed_phase():
    return gearbox_target(load_gearbox("seven-speed"), ["Cl2"])


@pytest.fixture(scope="module")
def speed_phase_fmu(speed_phase, tmp_path_factory):
    return export_fmu(speed_phase, tmp_path_factory.mktemp("fmu") / "speed_phase.fmu")


def test_speed_phase_fmu_is_valid(speed_phase_fmu):
    assert validate_fmu(str(speed_phase_fmu)) == []
    with zipfile.ZipFile(speed_phase_fmu) as zf:
        names = set(zf.namelist())
    assert {"modelDescription.xml", "binaries/linux64/seven_speed.so", "sources/fmi2Functions.h"} <= names
    assert not any(n.endswith(".py") for n in names)


def test_model_description_names_states_inputs_outputs_and_units(speed_phase, speed_phase_fmu):
    md = fmpy.read_model_description(str(speed_phase_fmu))
    by_name = {v.name: v for v in md.modelVariables}
    assert [v.variable.name for v in md.derivatives] == ["der(w_R3)", "der(w_C2)"]
    assert [v.derivative.name for v in (by_name["der(w_R3)"], by_name["der(w_C2)"])] == ["w_R3", "w_C2"]
    assert [v.name for v in md.modelVariables if v.causality == "input"] == list(speed_phase.functions.input_names)
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert "e(Cl2)" in outputs and "f(rav.I_S1)" in outputs  # locked clutch's torque, a derivative-causality speed
    assert by_name["w_R3"].unit == "rad/s" and by_name["tau_in"].unit == "N.m" and by_name["e(Cl2)"].unit == "N.m"
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == "seven_speed"
    assert "tau_Cl2" not in by_name  # a locked clutch's torque is a reaction (an output), not an input


def _reference(target, times):
    A, B, _, _ = target.model.state_space().numeric()
    fns = target.functions
    u = np.array([INPUTS.get(n, 0.0) for n in fns.input_names])
    x0 = np.array([X0[n] for n in fns.state_names])
    xs = _exact_states(A, B, x0, u, times)
    ys = np.array([np.array(fns.outputs(x, u)).ravel() for x in xs])
    return xs, ys


@pytest.mark.parametrize("fmi_type", ["ModelExchange", "CoSimulation"])
def test_speed_phase_simulation_matches_the_linear_mode(speed_phase, speed_phase_fmu, fmi_type):
    fns = speed_phase.functions
    names = [*fns.state_names, *fns.output_names]
    res = fmpy.simulate_fmu(
        str(speed_phase_fmu), fmi_type=fmi_type, stop_time=STOP, output_interval=0.01, relative_tolerance=1e-10,
        start_values={**INPUTS, **X0}, output=names,
    )
    xs, ys = _reference(speed_phase, res["time"])
    got_x = np.column_stack([res[n] for n in fns.state_names])
    got_y = np.column_stack([res[n] for n in fns.output_names])
    assert abs(got_x[-1, 0] - X0["w_R3"]) > 10.0  # the speeds really move (the inputs reached the model)
    np.testing.assert_allclose(got_x, xs, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(got_y, ys, rtol=1e-6, atol=1e-6)


def test_parameters_become_tunable_fmi_parameters(tmp_path):
    """A model with symbols: each becomes an FMI parameter with its start value; changing it changes the motion."""
    starts = {"I_m": 2.0, "C_k": 0.01, "R_d": 0.5}
    target = export_target(load_model("mass-spring-damper"), parameters=starts)
    path = export_fmu(target, tmp_path / "msd.fmu", x_start={target.functions.state_names[0]: 1.0})
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    params = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert params == starts
    states = list(target.functions.state_names)
    for values in (starts, {**starts, "I_m": 5.0}):
        res = fmpy.simulate_fmu(str(path), stop_time=2.0, output_interval=0.05, relative_tolerance=1e-10,
                                start_values={"I_m": values["I_m"], "e_F": 0.3}, output=states)
        A, B, _, _ = target.model.state_space().numeric(values)
        x0 = np.array([1.0 if i == 0 else 0.0 for i in range(len(states))])
        ref = _exact_states(A, B, x0, np.array([0.3]), res["time"])
        np.testing.assert_allclose(np.column_stack([res[n] for n in states]), ref, rtol=1e-6, atol=1e-8)


def test_directional_derivative_is_the_jacobian(speed_phase, speed_phase_fmu, tmp_path):
    from fmpy import extract, instantiate_fmu

    md = fmpy.read_model_description(str(speed_phase_fmu))
    fmu = instantiate_fmu(extract(str(speed_phase_fmu), unzipdir=str(tmp_path / "x")), md, fmi_type="ModelExchange")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    _, B, _, _ = speed_phase.functions.continuous()
    j = speed_phase.functions.input_names.index("tau_in")
    got = fmu.getDirectionalDerivative([vr["der(w_R3)"], vr["der(w_C2)"]], [vr["tau_in"]], [1.0])
    fmu.terminate()
    fmu.freeInstance()
    np.testing.assert_allclose(got, B[:, j], rtol=1e-12)


# --- bad input ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("locked", "why"), [(["Cl2", "Cl3", "Cl4"], "singular algebraic loop"),
                                              (["Cl4", "Br1", "Br2"], "causal conflict")])
def test_mode_that_does_not_derive_is_refused(locked, why):
    with pytest.raises(ModeNotDerivableError, match=rf"(?s)does not derive: .*{why}.*choose another --mode"):
        gearbox_target(load_gearbox("seven-speed"), locked)


def test_unknown_mode_of_a_graph_is_refused():
    with pytest.raises(ModeNotDerivableError, match=r"\{'nosuch': 'locked'\} of 'seven-speed' does not derive"):
        export_target(load_gearbox("seven-speed").bond_graph(), {"nosuch": "locked"})


def test_unbound_symbols_are_named():
    with pytest.raises(UnboundParameterError, match=r"\['C_k', 'I_m', 'R_d'\].*--param NAME=VALUE"):
        export_target(load_model("mass-spring-damper"))
    with pytest.raises(UnboundParameterError, match=r"\['R_d'\]"):
        export_target(load_model("mass-spring-damper"), parameters={"I_m": 1.0, "C_k": 0.1})


def test_existing_target_needs_force(speed_phase, speed_phase_fmu):
    before = speed_phase_fmu.read_bytes()
    with pytest.raises(TargetExistsError, match=r"exists; pass --force"):
        export_fmu(speed_phase, speed_phase_fmu)
    assert speed_phase_fmu.read_bytes() == before
    assert not [p for p in speed_phase_fmu.parent.iterdir() if p.name.startswith(".")]  # no staging left over


def test_force_replaces_atomically(speed_phase, tmp_path):
    path = tmp_path / "sp.fmu"
    path.write_bytes(b"old")
    export_fmu(speed_phase, path, force=True)
    assert validate_fmu(str(path)) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sp.fmu"]


@pytest.mark.parametrize(("name", "why"), [("7speed", "does not start with a letter"), ("---", "no letter"),
                                            ("int", "C keyword"), ("x" * 70, "at most 64")])
def test_names_that_are_not_c_identifiers(name, why):
    with pytest.raises(InvalidIdentifierError, match=why):
        c_identifier(name, "model identifier")
    with pytest.raises(InvalidIdentifierError, match=why):
        gearbox_target(load_gearbox("seven-speed"), ["Cl2"], identifier=name)


def test_sanitised_identifier():
    assert c_identifier("seven-speed 3->4") == "seven_speed_3_4"


def test_bad_output_spec_and_start_values(speed_phase, tmp_path):
    with pytest.raises(OutputSpecError):
        gearbox_target(load_gearbox("seven-speed"), ["Cl2"], outputs=["f(nosuch)"])
    with pytest.raises(ValueError, match=r"\['w_X'\], which are not states"):
        export_fmu(speed_phase, tmp_path / "a.fmu", x_start={"w_X": 1.0})
    with pytest.raises(ValueError, match=r"ends in \.fmu"):
        export_fmu(speed_phase, tmp_path / "a.zip")


def test_missing_fmpy_is_one_line_naming_the_extra(speed_phase, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "fmpy", None)  # as if not installed
    with pytest.raises(ImportError, match=r"pip install 'bondshift\[export\]'"):
        export_fmu(speed_phase, tmp_path / "a.fmu")
    assert list(tmp_path.iterdir()) == []
