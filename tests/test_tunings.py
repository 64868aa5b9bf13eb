"""The shipped tunings: data files, checked when read, each reproducing its stored cost.

Tolerance of the reproduction: 0.1 % of the stored cost.  The runs are deterministic (fixed
step, seeded nothing), so on one machine they repeat to the last digit; the margin is for
floating-point differences between platforms and solver builds.  It is well below what a
stored value that drifted from its record changes: one sample more or less of a speed phase
moves the cost by 0.7 % or more (PID: 2.894 against the 2.871 of the unrounded gains).
"""

from __future__ import annotations

import time

import pytest

from bondshift.calibration import load_calibration
from shift_control.tuning import CostScales
from shift_control.tunings import TUNINGS_DIR, TuningFileError, all_tunings, load_tuning, tuning_from_dict

REL_TOLERANCE = 1e-3
TUNINGS = sorted(all_tunings())


def _cost(t, speed_factor: float = 1.0) -> float:
    """The tuning cost of ``t`` over its scenarios, their engine speeds times ``speed_factor``: the mean, the exact and
    the noisy runs weighing half each (:func:`bondshift.results.record_weights`; one draw per point: the plain mean)."""
    from bondshift.experiments import tuning_cost
    from bondshift.results import record_weights, tuning_scenario

    costs = []
    for sc in t.scenarios:
        at = dict(sc, engine_speed_rpm=sc["engine_speed_rpm"] * speed_factor)
        costs.append(tuning_cost(t.controller, tuning_scenario(at, t.gearbox), t.durations,
                                 scales=CostScales(**t.scales), tuning_name=t.name))
    return sum(w * c for w, c in zip(record_weights(t.scenarios), costs, strict=True))


@pytest.mark.parametrize("key", TUNINGS)
def test_a_tuning_reproduces_its_stored_cost(key):
    t = all_tunings()[key]
    t0 = time.perf_counter()
    cost = _cost(t)
    assert cost == pytest.approx(t.cost, rel=REL_TOLERANCE), f"{t.path.name}: stored {t.cost}, reproduced {cost:.6f}"
    assert time.perf_counter() - t0 < 60.0


@pytest.mark.parametrize("key", TUNINGS)
def test_a_tuning_cost_does_not_hang_on_the_last_bits_of_its_operating_point(key):
    """The engine speeds raised by one part in 1e9: the cost stays within the reproduction tolerance.

    A shift whose cost jumps there would reproduce on one machine and not on another (other SIMD
    paths, other rounding): the MIMO MPC's 8HP 6 -> 5 coast downshift did, by 20 % of its peak jerk,
    while a QP's zero of 8.9e-16 N m held the oncoming clutch at its kiss pressure
    (``gearbox_models.actuator.RELEASE_REQUEST``).
    """
    t = all_tunings()[key]
    cost = _cost(t, 1.0 + 1e-9)
    assert cost == pytest.approx(t.cost, rel=REL_TOLERANCE), f"{t.path.name}: stored {t.cost}, nudged {cost:.6f}"


def test_the_tunings_ship_as_package_data_and_read_as_calibrations():
    import tomllib
    from pathlib import Path

    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert "tunings/*.toml" in pyproject["tool"]["setuptools"]["package-data"]["shift_control"]
    assert {p.stem for p in TUNINGS_DIR.glob("*.toml")} == set(TUNINGS)
    for key in TUNINGS:
        cal = load_calibration(TUNINGS_DIR / f"{key}.toml")  # the sweeps' format, as bondshift cycle reads it
        t = all_tunings()[key]
        assert cal.for_shift(*t.shifts[0]).controller == t.controller
        assert t.procedure and t.reproduce and t.cost > 0


def _data(**changes):
    data = {"version": 1, "tuning": {"controller": "pid", "cost": 1.0, "durations": [0.4],
                                     "scenarios": [{"from_gear": "3", "to_gear": "4", "engine_speed_rpm": 2500.0,
                                                    "engine_torque": 250.0}]},
            "shifts": {"3-4": {"controller": "pid", "settings": {"kp": 10.0, "ki": 5.0}}}}
    for path, value in changes.items():
        *head, last = path.split("__")
        d = data
        for k in head:
            d = d[k]
        d[last] = value
    return data


@pytest.mark.parametrize("changes, message", [
    ({"tuning__colour": "red"}, r"^x.toml: tuning.colour: unknown key; allowed: controller, name"),
    ({"tuning__controller": "pid_multi"}, r"^x.toml: tuning.controller: controller 'pid_multi' is gone; use pid"),
    ({"tuning__shift_types": ["PFDS", "XX"]}, r"^x.toml: tuning.shift_types\[1\]: unknown shift type 'XX'"),
    ({"tuning__cost": -1.0}, r"^x.toml: tuning.cost: expected a positive finite number"),
    ({"shifts__3-4__settings": {"kp": 10.0, "ki": 5.0, "speed": 1}},
     r"^x.toml: shifts.3-4.settings.speed: unknown pid setting"),
    ({"shifts__3-4__settings": {"kp": 1.0, "ki": 1.0, "clamp_floor": 2.0}},
     r"^x.toml: shifts.3-4.settings.clamp_floor: setting clamp_floor must be in \[0, 1\], found 2.0"),
    ({"shifts__3-4__settings": {"kp": -1.0, "ki": 1.0}}, r"^x.toml: shifts.3-4.settings.kp: gain kp must be non-neg"),
    ({"shifts__3-4__settings": {"kd": 1.0}}, r"^x.toml: shifts.3-4.settings: pid needs kp and ki"),
    ({"shifts__3-9": {"controller": "pid"}}, r"^x.toml: shifts.3-9: unknown gear '9'"),
])
def test_a_bad_tuning_names_the_file_the_key_path_and_what_is_allowed(changes, message):
    with pytest.raises(TuningFileError, match=message) as e:
        tuning_from_dict(_data(**changes), "x.toml")
    assert "\n" not in str(e.value)
    tuning_from_dict(_data(), "x.toml")  # the unchanged data is fine


def test_a_file_named_after_another_tuning_is_refused(tmp_path):
    src = (TUNINGS_DIR / "mpc.toml").read_text()
    (tmp_path / "mpc-other.toml").write_text(src)
    with pytest.raises(TuningFileError, match=r"^mpc-other.toml: the file of tuning 'mpc' is named mpc.toml"):
        load_tuning(tmp_path / "mpc-other.toml")
