"""``bondshift export``: the command line of issue 16 (FMU; one-line errors naming the fix)."""

from __future__ import annotations

import re

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="FMU tests need FMPy (pip install 'bondshift[export]')")
from fmpy.validation import validate_fmu  # noqa: E402

from tests.cli_helpers import run_main  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def test_export_fmu_of_a_gearbox_mode(capsys, tmp_path):
    out = tmp_path / "speed_phase.fmu"
    code, text, err = run_main(capsys, "export", "fmu", "seven-speed", "--mode", "Cl2=locked", "-o", str(out),
                               "--start", "w_R3=100", "--start", "tau_in=200")
    assert code == 0, err
    assert "2 states, 7 inputs" in text
    assert validate_fmu(str(out)) == []
    md = fmpy.read_model_description(str(out))
    assert md.coSimulation.modelIdentifier == "speed_phase"
    starts = {v.name: v.start for v in md.modelVariables}
    assert float(starts["w_R3"]) == 100.0 and float(starts["tau_in"]) == 200.0


def test_symbolic_gearbox_parameters_start_at_its_numbers(capsys, tmp_path):
    """--symbolic: ratios and inertias are FMI parameters; at their start values the FMU is the numeric one."""
    paths = {k: tmp_path / f"{k}.fmu" for k in ("numeric", "symbolic")}
    for kind, path in paths.items():
        extra = ["--symbolic"] if kind == "symbolic" else []
        code, _, err = run_main(capsys, "export", "fmu", "seven-speed", "--mode", "Cl2", "-o", str(path), *extra)
        assert code == 0, err
    md = fmpy.read_model_description(str(paths["symbolic"]))
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    assert "I_R3" in params and params["I_R3"].unit == "kg.m2" and validate_fmu(str(paths["symbolic"])) == []
    runs = {}
    for kind, path in paths.items():
        res = fmpy.simulate_fmu(str(path), stop_time=0.2, output_interval=0.02, relative_tolerance=1e-10,
                                start_values={"tau_in": 200.0, "tau_out": 100.0}, output=["w_R3", "w_C2"])
        runs[kind] = np.column_stack([res["w_R3"], res["w_C2"]])
    np.testing.assert_allclose(runs["symbolic"], runs["numeric"], rtol=1e-9, atol=1e-9)
    heavier = fmpy.simulate_fmu(str(paths["symbolic"]), stop_time=0.2, output_interval=0.02,
                                start_values={"tau_in": 200.0, "tau_out": 100.0,
                                              "I_R3": 2 * float(params["I_R3"].start)}, output=["w_R3"])
    assert abs(heavier["w_R3"][-1] - runs["numeric"][-1, 0]) > 1.0  # the parameter is really used


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["mass-spring-damper"], r"without a value: \['C_k', 'I_m', 'R_d'\]; give each one a \(start\) value "
                                 r"with --param NAME=VALUE"),
        (["seven-speed", "--mode", "Cl2,Cl3,Cl4"], r"does not derive: singular algebraic loop"),
        (["seven-speed", "--mode", "Cl9"], r"not shift elements of seven-speed"),
        (["seven-speed", "--id", "2fast"], r"'2fast' sanitises to '2fast', which does not start with a letter"),
        (["mass-spring-damper", "--param", "I_m"], r"--param 'I_m': expected NAME=VALUE"),
        (["seven-speed", "--mode", "Cl2", "--start", "w_X=1"], r"--start \['w_X'\]: not states or inputs"),
        (["mass-spring-damper", "--symbolic"], r"--symbolic applies to gearboxes"),
    ],
)
def test_bad_input_is_one_line(capsys, tmp_path, args, message):
    out = tmp_path / "m.fmu"
    code, _, err = run_main(capsys, "export", "fmu", *args, "-o", str(out))
    assert code == 2
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert re.search(message, err), err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_existing_fmu_is_refused_without_force(capsys, tmp_path):
    out = tmp_path / "m.fmu"
    out.write_bytes(b"keep me")
    code, _, err = run_main(capsys, "export", "fmu", "seven-speed", "--mode", "Cl2", "-o", str(out))
    assert code == 2 and "exists; pass --force" in err
    assert out.read_bytes() == b"keep me"
    code, _, err = run_main(capsys, "export", "fmu", "seven-speed", "--mode", "Cl2", "-o", str(out), "--force")
    assert code == 0, err
    assert validate_fmu(str(out)) == []
