"""Gear ratios, reflected inertias and static torques derived per gear; the ratio fit."""

import pytest
import sympy as sp

from gearbox_models.fit import DEFAULT_FIT_GEARS, fit_ratios, fit_tooth_counts
from gearbox_models.parameters import DEFAULT_GEARBOX, ClutchPack, GearboxParameters, effective_radius
from gearbox_models.seven_speed import SHIFT_TABLE
from gearbox_models.shift_table import analyse_gear, shift_elements_of_shift

# Quoted overall ratios of the thesis (section 2.1): expectations, never inputs of the model.
QUOTED = {"1": 4.67, "2": 2.54, "3": 1.71, "4": 1.18, "5": 1.00, "6": 0.80, "7": 0.72, "R": -3.78}
h1, h2, h3 = sp.symbols("h1 h2 h3", positive=True)
SUB = DEFAULT_GEARBOX.substitutions()


def test_ratio_expressions_follow_from_the_kinematics():
    # hand-derived from the Willis relations of the digest, for the gears that are short to derive
    k3 = h3 / (1 + h3)
    expected = {
        "1": h2 / (h1 * k3),  # C2 held, S1 = C3: w_S1 = (h2/h1) w_R2
        "3": 1 / k3,  # Ravigneaux turns as a block at the speed of C3
        "5": sp.Integer(1),  # direct drive
        "7": h2 / (1 + h2),  # C2 = R3, S2 held
        "R": -h2 / k3,  # C2 held, S2 = C3: w_S2 = -h2 w_R2
    }
    for gear, ref in expected.items():
        assert sp.simplify(analyse_gear(gear).ratio - ref) == 0, gear


@pytest.mark.parametrize("gear", DEFAULT_FIT_GEARS)
def test_default_ratios_meet_the_quoted_ones_for_the_fitted_gears(gear):
    ratio = float(analyse_gear(gear).ratio.subs(SUB))
    assert ratio == pytest.approx(QUOTED[gear], rel=5e-3)


def test_sixth_and_reverse_are_reported_as_they_are():
    fit = fit_ratios()
    assert fit.derived["6"] == pytest.approx(0.861, abs=2e-3)
    assert abs(fit.derived["R"]) == pytest.approx(4.40, abs=0.01)
    assert fit.residuals["6"] > 0.05  # the kinematics cannot meet the quoted 0.80
    assert "no" in fit.table().splitlines()[6]


def test_default_parameters_are_the_fit():
    fit = fit_ratios()
    assert fit.h == pytest.approx((DEFAULT_GEARBOX.h1, DEFAULT_GEARBOX.h2, DEFAULT_GEARBOX.h3), abs=1e-4)
    assert fit.max_fitted_residual < 1e-3


def test_full_fit_spreads_the_error():
    fit = fit_ratios(gears=list(QUOTED))
    assert 0.03 < max(abs(r) for r in fit.residuals.values()) < 0.07


def test_tooth_counts_can_be_assembled_and_fit():
    tc = fit_tooth_counts()
    rav, set3 = tc.teeth["rav"], tc.teeth["set3"]
    assert (rav["ring"] - rav["sun1"]) % 2 == 0 and (set3["ring"] - set3["sun"]) % 2 == 0
    assert (set3["ring"] - set3["sun"]) // 2 >= 12
    assert tc.fit.max_fitted_residual < 5e-3


def test_fit_rejects_bad_requests():
    with pytest.raises(ValueError, match="no quoted ratio for gear"):
        fit_ratios(gears=["1", "2", "9"])
    with pytest.raises(ValueError, match="fitting 3 ratios needs at least 3 gears"):
        fit_ratios(gears=["1", "2"])


def test_static_torques_match_the_field_figures():
    """Sanity figures (parameters.md): C3 carries about 0.56 T_in in 3rd, C1 about 0.75 T_in in 4th."""
    third = analyse_gear("3").static_torques
    fourth = analyse_gear("4").static_torques
    assert float(third["Cl3"].subs(SUB)) == pytest.approx(0.56, abs=0.01)
    assert float(fourth["Cl1"].subs(SUB)) == pytest.approx(0.75, abs=0.01)


def test_oncoming_slip_at_start_of_speed_phase():
    """In 3rd, C1's slip is about 0.41 x the input speed (parameters.md)."""
    from gearbox_models.modes import slip_speed_outputs

    model = analyse_gear("3").mode.model
    slips = slip_speed_outputs(model)
    ratio = sp.simplify(slips[0] / slips[-1])
    assert float(ratio.subs(SUB)) == pytest.approx(0.41, abs=0.01)


def test_direct_drive_reflects_all_inertias():
    inertia = analyse_gear("5").reflected_inertia
    I = sp.symbols("I_R3 I_C2 I_S2 I_S1 I_R2")
    I_C3 = sp.Symbol("I_C3")
    assert sp.simplify(inertia - (sum(I) + I_C3 * (h3 / (1 + h3)) ** 2)) == 0


def test_shift_elements_of_single_step_shifts():
    assert shift_elements_of_shift("3", "4") == ("Cl3", "Cl1", frozenset({"Cl2"}))
    for a, b in zip("123456", "234567", strict=True):
        off, on, stay = shift_elements_of_shift(a, b)
        assert off in SHIFT_TABLE[a] and on in SHIFT_TABLE[b] and len(stay) == 1
    with pytest.raises(ValueError, match="only shifts that release one"):
        shift_elements_of_shift("1", "5")
    with pytest.raises(ValueError, match="unknown gear"):
        shift_elements_of_shift("3", "8")


def test_clutch_capacity_from_geometry():
    assert effective_radius(0.09, 0.07) == pytest.approx(2 / 3 * (0.09**3 - 0.07**3) / (0.09**2 - 0.07**2))
    assert ClutchPack().max_dynamic_torque == pytest.approx(740, abs=5)
    with pytest.raises(ValueError, match="r_outer > r_inner"):
        effective_radius(0.05, 0.07)


@pytest.mark.parametrize("field", ["h1", "I_R3"])
@pytest.mark.parametrize("value", [-1.0, 0.0, float("nan")])
def test_gearbox_parameters_must_be_positive(field, value):
    with pytest.raises(ValueError, match=f"{field} must be a positive number"):
        GearboxParameters(**{field: value})
