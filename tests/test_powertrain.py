"""The powertrain model: engine, converter with lock-up, 7-speed gearbox, half shafts, vehicle.

Nothing about the results is typed in: state counts are compared with the degrees of
freedom of the gearbox alone (derived separately), the vehicle speed with the ratio chain
of the separately derived gearbox, and energy with the model's own power terms.
"""

import math
import random

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import fsolve

from bondgraph import DerivationError, ModeError
from gearbox_models.modes import analyse_mode
from gearbox_models.powertrain import (
    AERO_DRAG,
    CONVERTER_FLUID,
    CONVERTER_STATOR,
    ENGINE,
    GRADE_FORCE,
    LOCKUP,
    ROLLING_RESISTANCE,
    TURBINE,
    VEHICLE,
    WHEELS,
    converter_capacity_factor,
    converter_pump_torque,
    converter_torque_ratio,
    derive_powertrain,
    full_load_torque,
    gear_mode,
    piecewise_linear,
    powertrain,
    powertrain_mode,
    shift_mode,
)
from gearbox_models.seven_speed import SHIFT_TABLE
from gearbox_models.shift_table import analyse_gear
from gearbox_models.vehicle_parameters import (
    DEFAULT_POWERTRAIN,
    PowertrainParameterError,
    PowertrainParameters,
    kmh,
    rpm,
)

P = DEFAULT_POWERTRAIN
W_E, W_R3, V, GRADE, PEDAL = sp.symbols("w_e w_R3 v grade pedal")
LOCKED, SLIPPING = "locked", "slipping"

# (mode, locked gearbox elements, lock-up mode, expected states)
MODES = {
    "3rd, LU locked": (gear_mode("3"), SHIFT_TABLE["3"], LOCKED, ("w_e", "theta_hs", "v")),
    "3rd, LU slipping": (gear_mode("3", lockup=SLIPPING), SHIFT_TABLE["3"], SLIPPING, ("w_e", "w_R3", "theta_hs", "v")),
    "3->4, LU locked": (shift_mode("3", "4"), {"Cl2"}, LOCKED, ("w_e", "w_C2", "theta_hs", "v")),
    "3->4, LU slipping": (shift_mode("3", "4", lockup=SLIPPING), {"Cl2"}, SLIPPING,
                          ("w_e", "w_R3", "w_C2", "theta_hs", "v")),
}


def _value(expr, point) -> float:
    return float(sp.sympify(expr).xreplace(point))


def _random_point(model, rng: random.Random) -> dict:
    """A physically plausible point: speeds [rad/s], twist [rad], v [m/s], torques [N m]."""
    ranges = {"w_e": (60.0, 600.0), "theta_hs": (-0.2, 0.2), "v": (-5.0, 60.0), "pedal": (0.0, 1.0),
              "tau_int": (0.0, 100.0), "grade": (-0.3, 0.3)}
    point = {}
    for s in (*model.states, *model.inputs):
        lo, hi = ranges.get(s.name, (-400.0, 400.0) if s.name.startswith("tau") else (-100.0, 600.0))
        point[s] = rng.uniform(lo, hi)
    return point


# --- structure -------------------------------------------------------------------------------
def test_graph_builds_with_numbers_only():
    g = powertrain()
    assert {s.name for s in g.switched} == {LOCKUP, *(f"gearbox.{n}" for n in ("Cl1", "Cl2", "Cl3", "Cl4", "Br1",
                                                                                "Br2"))}
    assert g.mode()[0] == (LOCKUP, LOCKED)  # lockup_default
    assert dict(powertrain(lockup_default=SLIPPING).mode())[LOCKUP] == SLIPPING
    for el in g.elements.values():  # every parameter is a number: the only symbols are states and signals
        free = set().union(set(), *(e.free_symbols for e in el.expressions()))
        allowed = set(el.signal_symbols()) | {sp.Symbol("f"), sp.Symbol("e"), W_E}  # law placeholders
        assert free <= allowed, (el.name, free)


@pytest.mark.parametrize("name", list(MODES))
def test_state_vector_per_mode(name):
    mode, locked, lockup, expected = MODES[name]
    model = derive_powertrain(mode)
    assert tuple(map(str, model.states)) == expected
    assert model.parameters == ()
    # physics: the gearbox's own degrees of freedom (derived from the bare gearbox), one more when the
    # converter decouples engine and turbine, plus the half-shaft twist and the wheel/vehicle body (wheels and
    # vehicle are tied rigidly by the tyre, so one of them is in derivative causality)
    gearbox_dof = analyse_mode(locked).dof
    assert model.n_states == gearbox_dof + (lockup == SLIPPING) + 2
    derivative = model.causal_graph.derivative_storage
    assert TURBINE in derivative and WHEELS in derivative and ENGINE not in derivative
    assert model.mass_matrix.free_symbols == set()


def test_engine_held_by_the_locks_is_reported():
    # Cl1 + Br2 hold the gearbox input; with the lock-up clutch locked the engine cannot turn
    with pytest.raises(DerivationError, match="w_e"):
        derive_powertrain(powertrain_mode({"Cl1", "Br2"}))


# --- operating point in 3rd ---------------------------------------------------------------------
def _steady_state(lockup: str):
    """Steady state in 3rd at the turbine speed and torque of the upshift study.

    Unknowns: every state but the turbine speed, and the grade that holds the car at constant
    speed against that turbine torque (solved for ``sin(grade)``).  With the lock-up clutch
    locked the turbine torque is the engine torque, so the pedal follows from the full-load curve.
    """
    model = derive_powertrain(gear_mode(P.upshift_from_gear, lockup=lockup))
    w_t = rpm(P.upshift_turbine_speed_rpm)
    inputs = dict.fromkeys((u for u in model.inputs if u != GRADE), 0.0)
    turbine_state = W_E if lockup == LOCKED else W_R3
    if lockup == LOCKED:
        inputs[PEDAL] = P.upshift_turbine_torque / _value(full_load_torque(W_E), {W_E: w_t})
    else:
        inputs[PEDAL] = 0.75
    s = sp.Symbol("sin_grade")
    unknowns = [x for x in model.states if x != turbine_state]
    forcing = model.forcing.xreplace({**inputs, turbine_state: w_t}).xreplace({sp.sin(GRADE): s})
    f = sp.lambdify([*unknowns, s], list(forcing), "math")
    guess = {"w_e": 1.1 * w_t, "theta_hs": 0.1, "v": 15.0}
    z, _info, ok, msg = fsolve(lambda z: f(*z), [*(guess[str(x)] for x in unknowns), 0.1], full_output=True,
                              xtol=1e-12)
    assert ok == 1, msg
    point = {**inputs, turbine_state: w_t, **dict(zip(unknowns, z[:-1], strict=True)), GRADE: math.asin(z[-1])}
    return model, point


def _turbine_torque(model, point) -> float:
    """Torque the lock-up clutch and the converter deliver to the turbine shaft [N m]."""
    return _value(model.effort(LOCKUP) + model.effort(CONVERTER_FLUID) - model.effort(CONVERTER_STATOR), point)


def test_vehicle_speed_in_third_at_the_upshift_point():
    model, point = _steady_state(LOCKED)
    v = _value(model.flow(VEHICLE), point)
    w_t = _value(model.flow(TURBINE), point)
    assert w_t == pytest.approx(rpm(2500.0))
    assert _value(model.flow(ENGINE), point) == pytest.approx(w_t)
    assert _turbine_torque(model, point) == pytest.approx(P.upshift_turbine_torque)
    assert 53.0 < kmh(v) < 57.0  # about 55 km/h
    # the same speed from the ratio chain of the separately derived bare gearbox
    ratio = float(analyse_gear("3", P.gearbox).ratio)
    assert v == pytest.approx(w_t / ratio / P.final_drive_ratio * P.wheel_radius, rel=1e-9)
    # and the wheels turn with the final-drive output: no twist rate in steady state
    assert _value(model.flow(WHEELS), point) * P.wheel_radius == pytest.approx(v)
    assert 0.0 < point[GRADE] < 0.3  # a steep hill holds 250 N m at constant speed


def test_converter_operating_point_with_the_lockup_open():
    model, point = _steady_state(SLIPPING)
    w_e, w_t = _value(model.flow(ENGINE), point), _value(model.flow(TURBINE), point)
    sr = w_t / w_e
    assert 0.8 < sr < 1.0  # near the coupling point at part load
    t_p = _value(model.effort(CONVERTER_FLUID), point)
    assert t_p == pytest.approx(0.75 * _value(full_load_torque(W_E), {W_E: w_e}))  # pump absorbs the engine torque
    tr = _turbine_torque(model, point) / t_p
    assert tr == pytest.approx(_value(converter_torque_ratio(sp.Float(sr)), {}), rel=1e-9)
    assert 1.0 <= tr < 1.2


def test_driveline_shuffle_frequency_in_third():
    model, point = _steady_state(LOCKED)
    # engine torque held: at 2500 rpm the full-load curve is on its plateau, d T_full / d w_e = 0
    assert _value(sp.diff(full_load_torque(W_E), W_E), point) == 0.0
    real = {x: sp.Symbol(x.name, real=True) for x in model.states}  # |v| differentiates to sign(v)
    forcing = model.forcing.xreplace(real)
    jac = forcing.jacobian([real[x] for x in model.states])
    at = {real.get(k, k): val for k, val in point.items()}
    A = np.linalg.solve(np.array(model.mass_matrix, dtype=float), np.array(jac.xreplace(at).evalf(), dtype=float))
    eig = np.linalg.eigvals(A)
    oscillatory = [lam for lam in eig if abs(lam.imag) > 1e-6]
    assert len(oscillatory) == 2
    lam = oscillatory[0]
    f_hz = abs(lam.imag) / (2 * math.pi)
    zeta = -lam.real / abs(lam)
    assert 3.0 < f_hz < 8.0
    assert 0.02 < zeta < 0.3
    assert all(lam.real < 0 for lam in eig)


# --- converter ---------------------------------------------------------------------------------
def test_converter_curves():
    assert _value(converter_torque_ratio(sp.Float(0.0)), {}) == pytest.approx(2.0)
    assert _value(converter_capacity_factor(sp.Float(0.0)), {}) == pytest.approx(15.0)
    assert _value(converter_torque_ratio(sp.Float(1.0)), {}) == pytest.approx(1.0)
    assert _value(converter_capacity_factor(sp.Float(1.0)), {}) == pytest.approx(35.0)
    # K is in rad/s/sqrt(N m): at 350 N m the converter stalls near 2700 rpm
    w_stall = 15.0 * math.sqrt(350.0)
    assert _value(converter_pump_torque(sp.Float(w_stall), sp.Float(0.0)), {}) == pytest.approx(350.0)
    assert 2400.0 < w_stall / rpm(1.0) < 3000.0


def test_converter_in_the_model_at_stall():
    model = derive_powertrain(gear_mode("3", lockup=SLIPPING))
    w_e = rpm(2000.0)
    point = dict.fromkeys((*model.states, *model.inputs), 0.0)
    point[W_E] = w_e  # turbine (and car) at standstill
    t_p = _value(model.effort(CONVERTER_FLUID), point)
    assert t_p == pytest.approx((w_e / 15.0) ** 2)
    assert _turbine_torque(model, point) == pytest.approx(2.0 * t_p)  # tau_LU = 0


def test_converter_dissipates_in_drive():
    sr = np.linspace(0.0, 1.0, 201)
    tr = np.array([_value(converter_torque_ratio(sp.Float(x)), {}) for x in sr])
    assert np.all(tr * sr <= 1.0 + 1e-12)  # efficiency at most one over the whole map
    model = derive_powertrain(gear_mode("3", lockup=SLIPPING))
    loss = model.power(CONVERTER_FLUID) + model.power(CONVERTER_STATOR)
    rng = random.Random(5)
    for _ in range(20):
        point = _random_point(model, rng)
        point[W_R3] = rng.uniform(0.0, 1.0) * point[W_E]  # forward drive: 0 <= w_t <= w_e
        assert _value(loss, point) >= -1e-9


# --- energy ----------------------------------------------------------------------------------------
ENERGY_MODES = {
    **{name: spec[0] for name, spec in MODES.items()},
    "1st, LU locked": gear_mode("1"),
    "7th, LU slipping": gear_mode("7", lockup=SLIPPING),
    "R, LU locked": gear_mode("R"),
}


@pytest.mark.parametrize("name", list(ENERGY_MODES))
def test_energy_balance(name):
    """d/dt (stored energy) = source power - dissipation, at random points, in every mode."""
    model = derive_powertrain(ENERGY_MODES[name])
    args = [*model.states, *model.inputs]
    terms = sp.lambdify(args, [model.time_derivative(model.stored_energy()), model.source_power(),
                               model.dissipation()], "math")
    rng = random.Random(list(ENERGY_MODES).index(name))
    for _ in range(8):
        point = _random_point(model, rng)
        d_energy, sources, dissipation = terms(*(point[s] for s in args))
        scale = max(abs(sources), abs(dissipation), 1.0)
        assert d_energy == pytest.approx(sources - dissipation, abs=1e-9 * scale)


def test_road_load_dissipates_and_grade_pulls_back():
    model = derive_powertrain(gear_mode("3"))
    road = model.power(ROLLING_RESISTANCE) + model.power(AERO_DRAG)
    for v in np.linspace(-40.0, 60.0, 41):
        assert _value(road, {V: float(v)}) >= 0.0
    at_55 = {V: 55 / 3.6}
    expected = P.vehicle_mass * P.gravity * P.rolling_resistance + 0.5 * P.air_density * P.drag_area * (55 / 3.6) ** 2
    assert _value(model.effort(ROLLING_RESISTANCE) + model.effort(AERO_DRAG), at_55) == pytest.approx(expected,
                                                                                                      rel=1e-6)
    uphill = {GRADE: 0.1, V: 10.0}
    assert _value(model.power(GRADE_FORCE), uphill) > 0  # climbing: power flows from the car into the grade
    assert _value(model.effort(GRADE_FORCE), uphill) == pytest.approx(-P.vehicle_mass * P.gravity * math.sin(0.1))


# --- helpers and parameters ------------------------------------------------------------------------
def test_piecewise_linear():
    x = sp.Symbol("x")
    pl = piecewise_linear(x, [0.0, 1.0, 3.0], [2.0, 4.0, 0.0])
    for at, expected in [(-1.0, 2.0), (0.0, 2.0), (0.5, 3.0), (1.0, 4.0), (2.0, 2.0), (3.0, 0.0), (9.0, 0.0)]:
        assert _value(pl, {x: at}) == pytest.approx(expected)
    with pytest.raises(ValueError, match="increasing"):
        piecewise_linear(x, [0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="two breakpoints"):
        piecewise_linear(x, [0.0], [1.0])
    curve = full_load_torque(W_E)
    assert _value(curve, {W_E: rpm(1000.0)}) == pytest.approx(200.0)
    assert _value(curve, {W_E: rpm(3000.0)}) == pytest.approx(350.0)
    assert _value(curve, {W_E: rpm(6000.0)}) == pytest.approx(280.0)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"vehicle_mass": -1700.0}, "vehicle_mass"),
        ({"wheel_radius": 0.0}, "wheel_radius"),
        ({"halfshaft_damping": -1.0}, "halfshaft_damping"),
        ({"engine_inertia": float("nan")}, "engine_inertia"),
        ({"full_load_speeds_rpm": (1000.0, 900.0, 4500.0, 6000.0)}, "increasing"),
        ({"converter_torque_ratios": (2.0, 1.8, 1.5)}, "breakpoints but"),
        ({"converter_k_speed_ratios": (0.1, 0.25, 0.5, 0.75, 0.9, 1.0)}, "0..1"),
        ({"converter_capacity_factors": (15.0, 15.0, 15.0, 16.0, 18.0, -35.0)}, "positive"),
    ],
)
def test_bad_parameters_are_rejected(change, match):
    with pytest.raises(PowertrainParameterError, match=match):
        PowertrainParameters(**change)


def test_bad_arguments_are_rejected():
    with pytest.raises(ModeError):
        powertrain(lockup_default="open")
    with pytest.raises(PowertrainParameterError):
        powertrain(params={"vehicle_mass": 1700.0})
    with pytest.raises(ModeError):
        gear_mode("3", lockup="half")
    with pytest.raises(ValueError, match="unknown gear"):
        gear_mode("9")
    with pytest.raises(ValueError, match="shift element"):
        powertrain_mode({"Cl9"})
