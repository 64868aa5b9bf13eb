"""The one tuning search, :func:`shift_control.tuning.log_search`: its axis sweep (step 4), on known optima."""

import math

import numpy as np
import pytest

from shift_control.tuning import log_search

BOX = {f"w{i}": (1e-3, 10.0) for i in range(7)} | {"handover": (0.06, 0.25)}


def _bowl_with_an_edge(v):
    """A smooth bowl at 0.1 in every weight, and 0.5 lower with the handover within 2 % of its lower bound.

    The edge is what Nelder-Mead in eight dimensions does not find (the tunings' handover time, session 7);
    the sweep's lowest level is the bound itself.
    """
    bowl = sum((math.log10(v[k]) + 1.0) ** 2 for k in v if k != "handover") + (math.log10(v["handover"] / 0.15)) ** 2
    return bowl - (0.5 if v["handover"] < 0.06 * 1.02 else 0.0)


def test_the_sweep_finds_a_better_level_on_one_axis_and_costs_its_evaluations():
    plain = log_search(_bowl_with_an_edge, BOX, max_evaluations=80)
    swept = log_search(_bowl_with_an_edge, BOX, max_evaluations=80, sweep_points=5)
    assert plain.values["handover"] > 0.07  # Nelder-Mead stays in the bowl
    assert swept.values["handover"] == pytest.approx(0.06)
    assert swept.cost < plain.cost - 0.3  # 0.5 less the bowl's 0.16 at the bound
    assert plain.n_evaluations <= swept.n_evaluations <= plain.n_evaluations + len(BOX) * 5
    assert [c for _, c in swept.history[:plain.n_evaluations]] == [c for _, c in plain.history]  # steps 1-3 alike


def test_without_levels_the_search_is_the_old_one():
    a = log_search(_bowl_with_an_edge, BOX, max_evaluations=60)
    b = log_search(_bowl_with_an_edge, BOX, max_evaluations=60, sweep_points=0)
    assert a.values == b.values and a.n_evaluations == b.n_evaluations


def test_the_sweep_never_returns_a_worse_point():
    rng = np.random.default_rng(3)
    shift = rng.uniform(-2.0, 0.5, size=3)

    def cost(v):
        return float(sum((math.log10(x) - s) ** 2 for x, s in zip(v.values(), shift, strict=True)))

    box = {"a": (1e-3, 10.0), "b": (1e-3, 10.0), "c": (1e-3, 10.0)}
    plain = log_search(cost, box, max_evaluations=40)
    swept = log_search(cost, box, max_evaluations=40, sweep_points=4)
    assert swept.cost <= plain.cost


@pytest.mark.parametrize("levels", [1, -2, True, 2.5, "4"])
def test_bad_sweep_levels_are_refused(levels):
    with pytest.raises(ValueError, match=r"sweep_points must be 0 \(no sweep\) or an integer of at least 2"):
        log_search(_bowl_with_an_edge, BOX, sweep_points=levels)
