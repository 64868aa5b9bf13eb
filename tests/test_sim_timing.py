"""Bad durations and sample times are refused before anything runs, with the right figures (issue 17 item 14).

Before: ``--duration 0``/``-1`` and ``--dt inf`` ended in ``TypeError: 'NoneType' object is not
iterable`` after the set-up, and ``--dt 0.05`` ran the whole simulation and then failed with
"must be in (0, 10) Hz (Nyquist at 20 Hz)": the Nyquist frequency at 50 ms is 10 Hz.
"""

import math
import re

import pytest
from cli_helpers import run_main

from bondshift.scenarios import ScenarioError, ShiftScenario
from simulator import Command, FrictionSpec, HybridPlant, HybridSimulator, SimulationError
from simulator.hybrid import timing_error

BAD_TIMING = [
    (0.0, 0.01, r"the duration must be a positive finite number of seconds, found 0.0"),
    (-1.0, 0.01, r"the duration must be a positive finite number of seconds, found -1.0"),
    (math.nan, 0.01, r"positive finite number of seconds, found nan"),
    (math.inf, 0.01, r"positive finite number of seconds, found inf"),
    (0.005, 0.01, r"the duration 0.005 s is shorter than one sample of 0.01 s; use at least 0.01 s"),
    (1.0, 0.03, r"the sample time 0.03 s does not divide the duration 1 s; .* \(e.g. 0.99 s\)"),
    (3.0, math.inf, r"the sample time dt must be a finite number of at least 0.0001 s, found inf"),
    (3.0, math.nan, r"the sample time dt must be a finite number .*, found nan"),
    (3.0, 0.0, r"sample time 0 s is below the integrator's minimum 0.0001 s; use dt >= 0.0001"),
    (3.0, -0.01, r"sample time -0.01 s is below the integrator's minimum"),
    (3.0, "0.01", r"the sample time dt must be a finite number .*, found '0.01'"),
]


@pytest.mark.parametrize(("duration", "dt", "match"), BAD_TIMING)
def test_timing_error_table(duration, dt, match):
    problem = timing_error(duration, dt)
    assert problem is not None and re.search(match, problem), problem


@pytest.mark.parametrize(("duration", "dt"), [(3.0, 0.01), (0.01, 0.01), (1.0, 1e-4), (2.4, 0.04)])
def test_good_timing_passes(duration, dt):
    assert timing_error(duration, dt) is None


@pytest.mark.parametrize(("duration", "dt", "match"), BAD_TIMING[:-1])
def test_the_scenario_refuses_bad_timing(duration, dt, match):
    with pytest.raises(ScenarioError, match=match):
        ShiftScenario(duration=duration, dt=dt)


@pytest.mark.parametrize(
    ("dt", "match"),
    [
        (0.05, r"dt 0.05 s is too long for the jerk metric: jerk cut-off 10 Hz must be below the Nyquist frequency "
               r"10 Hz of the sample time 0.05 s \(20 Hz sample rate\); use a sample time below 0.05 s"),
        (0.1, r"Nyquist frequency 5 Hz of the sample time 0.1 s \(10 Hz sample rate\)"),
    ],
)
def test_a_sample_time_too_long_for_the_jerk_filter_is_refused_by_the_scenario(dt, match):
    with pytest.raises(ScenarioError, match=match):
        ShiftScenario(duration=3.0, dt=dt)


def test_the_simulator_refuses_a_zero_duration_with_a_typed_error():
    import sympy as sp

    from bondgraph import Builder, I, OneJunction, Se, Sf, Switched, ZeroJunction

    b = Builder("timing_rig")
    b.add(Se("T", effort="tau_in", signals=("tau_in",)), OneJunction("w1"), I("J1", inertia=0.2, state="w1"),
          ZeroJunction("s"), Switched("K", {"slipping": Se("K", effort="tau_K", signals=("tau_K",)),
                                             "locked": Sf("K", flow=0)}),
          OneJunction("w2"), I("J2", inertia=0.5, state="w2"))
    for tail, head in (("T", "w1"), ("w1", "J1"), ("w1", "s"), ("s", "K"), ("s", "w2"), ("w2", "J2")):
        b.bond(tail, head)
    w, c = sp.symbols("w c")
    plant = HybridPlant(b.build(), {"K": FrictionSpec(c * sp.sign(w), w, c)}, {}, ["tau_in"])
    with pytest.raises(SimulationError, match=r"sample time dt must be a finite number .* found inf"):
        HybridSimulator(plant, dt=math.inf)
    sim = HybridSimulator(plant, dt=0.01)
    for duration in (0.0, -1.0):
        with pytest.raises(SimulationError, match=r"the duration must be a positive finite number"):
            sim.run(duration, {"J1": 1.0, "J2": 0.0}, set(), lambda m: Command({"tau_in": 0.0}, {"K": 0.0}))


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--duration", "0"], "the duration must be a positive finite number of seconds, found 0.0"),
        (["--duration", "-1"], "found -1.0"),
        (["--dt", "inf"], "the sample time dt must be a finite number of at least 0.0001 s, found inf"),
        (["--dt", "0.05"], "Nyquist frequency 10 Hz of the sample time 0.05 s (20 Hz sample rate)"),
    ],
)
def test_simulate_refuses_bad_timing_in_one_line_before_running(tmp_path, capsys, args, match):
    code, _out, err = run_main(capsys, "simulate", "-c", "ramp", *args, "-o", str(tmp_path / "out"))
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("error: ScenarioError: ")
    assert match in err
    assert "TypeError" not in err
    assert not (tmp_path / "out").exists(), "nothing ran, nothing was written"
