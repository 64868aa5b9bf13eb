"""Renewing the stored tunings: the searches of ``python -m bondshift.results --retune``, the files they write.

The searches themselves are reproduced by ``tests/test_tunings.py`` (each stored cost); here: which
searches a renewal runs and in what order, that a written file reads back as what was found (the
planned-path choice included), the bad command lines, and the power-off fill of the shared phases
that the last renewal was for.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from bondshift import results as R  # noqa: N812 (the module under test, short)
from bondshift.noise_check import FIRST_DRAW
from shift_control.phases import ShiftType
from shift_control.pid_shift import PIDShiftSettings
from shift_control.tunings import tuning_from_dict


def test_a_renewal_searches_each_type_before_its_pairs_and_chooses_the_path_of_a_pfus():
    jobs = R.retune_jobs(["PFUS"], ["pid", "mpc", "mimo_mpc"])
    kinds = [(j["controller"], j["pair"]) for j in jobs]
    assert kinds[:3] == [("pid", None), ("mpc", None), ("mimo_mpc", None)]  # the pairs start from the types
    assert {j["pair"] for j in jobs[3:]} == set(R.PAIR_TUNINGS[ShiftType.PFUS])
    assert [j["controller"] for j in jobs[3:]].count("mpc") == 0  # the SISO MPC has type tunings only
    assert {j["path"] for j in jobs if j["controller"] == "mimo_mpc"} == {"choose"}
    assert {j["path"] for j in jobs if j["controller"] == "pid"} == {"with"}


def test_a_renewal_of_another_gearbox_has_its_pairs_only():
    jobs = R.retune_jobs(["POUS", "PFDS"], ["mimo_mpc"], "zf-8hp70")
    pairs = R.GEARBOX_PAIR_TUNINGS["zf-8hp70"]
    assert [j["pair"] for j in jobs] == [*pairs[ShiftType.POUS], *pairs[ShiftType.PFDS]]
    assert {j["gearbox"] for j in jobs} == {"zf-8hp70"} and {j["path"] for j in jobs} == {"with"}


@pytest.mark.parametrize("types, controllers, match", [
    (["XX"], ["pid"], "unknown shift type 'XX'; types: POUS, PODS, PFUS, PFDS"),
    (["PFUS"], ["ramp"], "no tunings of 'ramp' to renew; ids: mimo_mpc, pid, mpc"),
])
def test_a_renewal_of_what_has_no_tunings_is_refused(types, controllers, match):
    with pytest.raises(ValueError, match=match):
        R.retune_jobs(types, controllers)


def _found(planned=True, other=None, records=None):
    records = records or R.pair_records("5", "6", "PFUS")
    out = {"values": {"r_clutch": 0.5, "q_output": 0.4, "kp": 8.04, "ki": 4.02}, "cost": 0.4264, "search_cost": 0.4260,
           "screen_cost": 0.4341, "n_evaluations": 80, "n_screen": 16, "max_evaluations": 80, "records": records,
           "base": "mimo_mpc-pfus", "gearbox": "seven-speed", "wall_s": 58.0,
           "box": {"r_clutch": (1e-3, 10.0), "q_output": (1e-3, 10.0)}, "planned": planned}
    if other is not None:
        out["other"] = other
    return out


def test_a_pair_file_reads_back_as_found_and_says_the_path_choice():
    found = _found(planned=False, other={"planned": True, "cost": 0.5, "values": {}})
    text = R.pair_tuning_text("mimo_mpc", "PFUS", "5", "6", found, "2026-12-17")
    t = tuning_from_dict(tomllib.loads(text), "mimo_mpc-pfus-5-6.toml")
    assert t.key == "mimo_mpc-pfus-5-6" and not t.planned and t.exact and t.cost == pytest.approx(0.4264)
    assert t.values["q_output"] == 0.4 and len(t.scenarios) == 4  # both points exact, then with the sensors' noise
    assert [sc.get("speed_noise_rpm", 0.0) for sc in t.scenarios] == [0.0, 0.0, 2.0, 2.0]
    assert "the same procedure with it reached 0.5000, so the tuning without it is kept" in t.procedure
    assert t.reproduce.endswith("--tune mimo_mpc PFUS 5-6 --choose-path")


def test_a_second_round_with_the_sweep_says_where_it_started_and_how_to_reproduce_it():
    found = {**_found(), "sweep_points": 5, "start_name": "mimo_mpc-pfus-5-6", "start": {"r_clutch": 0.4}}
    text = R.pair_tuning_text("mimo_mpc", "PFUS", "5", "6", found, "2026-12-17")
    t = tuning_from_dict(tomllib.loads(text), "mimo_mpc-pfus-5-6.toml")
    assert "from mimo_mpc-pfus-5-6.toml's values as stored before this search (r_clutch 0.4)" in t.procedure
    assert "at most 80 evaluations and an axis sweep of 5 levels per value: 80" in t.procedure
    assert t.reproduce.endswith("--tune mimo_mpc PFUS 5-6 --sweep-points 5 --from-stored")
    first = R.pair_tuning_text("mimo_mpc", "PFUS", "5", "6", _found(), "2026-12-17")
    assert "from mimo_mpc-pfus.toml's values" in first and "axis sweep" not in first  # the first round, as before


def test_renewal_jobs_carry_the_sweep_and_the_second_round():
    jobs = R.retune_jobs(["PODS"], ["mimo_mpc"], sweep_points=5, from_stored=True)
    assert {j["sweep_points"] for j in jobs} == {5}
    assert [j["from_stored"] for j in jobs if j["pair"] is not None] == [True] * len(R.PAIR_TUNINGS[ShiftType.PODS])
    assert "from_stored" not in next(j for j in jobs if j["pair"] is None)  # a type tuning has one round


def test_a_second_round_needs_a_stored_tuning():
    with pytest.raises(KeyError, match="no stored tuning mimo_mpc-pous-3-4 to start from"):
        R.tune_pair("mimo_mpc", "POUS", "3", "4", from_stored=True)


def test_a_type_file_is_the_types_default_with_one_table_per_shift():
    found = _found(records=R.type_records("PFUS"))
    text = R.type_tuning_text("mimo_mpc", "PFUS", found, "2026-12-17")
    t = tuning_from_dict(tomllib.loads(text), "mimo_mpc-pfus.toml")
    assert t.key == "mimo_mpc-pfus" and t.planned and not t.exact
    assert t.shift_types == (ShiftType.PFUS,) and list(t.shifts) == [("1", "2"), ("4", "5")]
    assert t.reproduce == "python -m bondshift.results --tune mimo_mpc PFUS"
    assert "planned = false" not in text and "bondshift.results.tune_type" in t.procedure


@pytest.mark.parametrize("argv, message", [
    (["--tune", "mpc", "PFUS", "5-6"], "mpc has type tunings only (--tune mpc PFUS); pairs are tuned for pid and"),
    (["--tune", "pid", "PFUS", "--without-path"], "--without-path and --choose-path are for mimo_mpc"),
    (["--tune", "pid"], "--tune takes ID TYPE or ID TYPE FROM-TO"),
    (["--tune", "pid", "PFUS", "--gearbox", "zf-8hp70"], "a type tuning is the seven-speed's"),
    (["--retune", "PFUS", "--controllers", "ramp"], "no tunings of 'ramp' to renew"),
    (["--retune", "XX"], "unknown shift type 'XX'; types: POUS"),
    (["--tune", "pid", "PFUS", "5-6", "--gearbox", "simpson-3"], "gearbox 'simpson-3' has no tag for its tunings"),
    (["--tune", "pid", "PFUS", "5-9"], "unknown gear '9' of seven-speed"),
    (["--tune", "pid", "PFUS", "56"], "a shift is written FROM-TO (e.g. '3-4'), found '56'"),
    (["--tune", "pid", "PFUS", "--noise-draws", "0"], "noise draws must be an integer in 1-8"),
])
def test_a_bad_tuning_command_line_exits_2_with_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        R.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert message in err


@pytest.mark.parametrize("shift_type", list(ShiftType))
def test_prep_fills_to_the_kiss_level_in_a_pfus_only(shift_type):
    s = PIDShiftSettings()
    expected = s.kiss_request if shift_type is ShiftType.PFUS else s.fill_request
    assert s.prep_request(shift_type) == expected


@pytest.mark.parametrize("controller", ["pid", "mpc", "mimo_mpc"])
def test_the_fill_level_is_searched_in_a_pfds_from_the_shared_20_nm(controller):
    from shift_control.tunings import tuning

    assert R.pair_box(controller, "PFDS")["fill_request"] == R.type_box(controller, "PFDS")["fill_request"] == (2, 30)
    assert "fill_request" not in R.type_box(controller, "PODS")
    base = tuning(controller, "default")
    assert R.search_start(controller, R.type_box(controller, "PFDS"), base)["fill_request"] == 20.0


@pytest.mark.parametrize("shift_type", ["PODS", "POUS", "PFDS", "PFUS"])
def test_the_kickdown_handover_is_searched_only_in_a_mimo_pods_and_starts_at_its_tuning(shift_type):
    from shift_control.tunings import default_tuning

    in_pods = shift_type == "PODS"
    key = "trajectory_handover_time"
    for box in (R.pair_box, R.type_box):
        in_pous_pair = box is R.pair_box and shift_type == "POUS"  # with the slip exponent (TRAJECTORY_BOX)
        assert (key in box("mimo_mpc", shift_type)) is (in_pods or in_pous_pair)
        assert key not in box("pid", shift_type)
    if in_pods:
        assert R.pair_box("mimo_mpc", "PODS")[key] == R.TRAJECTORY_BOX[key]
        base = default_tuning("mimo_mpc", "PODS")
        x0 = R.search_start("mimo_mpc", R.pair_box("mimo_mpc", "PODS"), base)
        assert x0["trajectory_handover_time"] == base.values["trajectory_handover_time"]


def test_a_pfus_speed_phase_starts_without_the_fill_drag():
    # the oncoming clutch filled at 20 N m carried 7.5 N m at the start of the 5 -> 6's speed phase (the
    # offgoing clutch slipped with that step); filled at the kiss level it stays at its 2 N m
    from bondshift.experiments import make_controller
    from bondshift.scenarios import run_shift
    from gearbox_models.shift_table import shift_elements_of_shift

    sc = R.scenario_of("5", "6", R.Point(2500.0))
    run = run_shift(sc, make_controller("pid", sc, 0.4), "pid")
    speed = run.results.phase("SPEED")
    t = run.results.time
    window = (t >= speed.start) & (t < speed.start + 0.3)
    _, oncoming, _ = shift_elements_of_shift("5", "6", sc.params.gearbox)
    cap = np.abs(run.results.signals[f"tau_{oncoming}"][window])
    assert cap.max() <= 1.05 * PIDShiftSettings().kiss_request


def test_a_renewal_keeps_a_stored_tuning_that_is_still_as_good():
    from shift_control.tunings import tuning

    stored = tuning("pid", "pous-6-7")  # the controllers under it did not change: it reproduces its cost
    assert "reproduces its" in R.stored_is_better(stored.key, stored.cost * 1.01)
    assert R.stored_is_better(stored.key, stored.cost * 0.99) == ""  # the search did better: replaced
    assert R.stored_is_better("pid-pous-9-9", 1.0) == ""  # nothing stored
    assert R.stored_is_better("pid-3-4", 1e6) == ""  # another procedure's (0.3, 0.4 and 0.5 s): not comparable


def test_the_tunings_table_is_read_from_the_files():
    from shift_control.tunings import tuning

    table = R.tunings_table(markdown=True).splitlines()
    assert table[0] == "| gearbox | type | pair | pid | mimo_mpc (path) | mpc |"
    row = next(r for r in table if r.startswith("| seven-speed | POUS | 6-7 |"))
    assert f"{tuning('pid', 'pous-6-7').cost:.4f}" in row and "(path)" in row and row.endswith("| - |")
    assert sum(r.startswith("| zf-8hp70 |") for r in table) == 21  # POUS, PFDS and (session 12) PODS pairs


def test_more_noise_draws_give_each_point_draws_of_its_own_and_weigh_the_noise_as_one_draw_does():
    # a search on one draw per point learnt that draw (session 12: the seven-speed's 3 -> 2 PFDS amplified 2 rpm 3 x)
    one = R.pair_records("3", "2", "PFDS")
    three = R.pair_records("3", "2", "PFDS", noise_draws=3)
    assert three[:4] == one  # the same exact runs and the same first draw: one draw is what was stored before
    draws = [r["noise_draw"] for r in three[2:]]
    assert draws == [0, 1, 2, 3, 4, 5] and len(set(draws)) == len(draws)  # never the same noise twice
    assert max(draws) < FIRST_DRAW  # experiment 6b's draws stay unseen
    widest = max(len(R.type_records(t)) for t in R.TUNING_SCENARIOS) // 2  # a shipped search's scenarios
    assert widest * R.MAX_NOISE_DRAWS <= FIRST_DRAW  # even at the most draws
    assert R.noise_draws_of(one) == 1 and R.noise_draws_of(three) == 3 and R.noise_draws_of(one[:2]) == 0
    assert R.record_weights(one) == [0.25] * 4  # one draw per point: the plain mean, as every stored cost
    w = R.record_weights(three)
    assert sum(w[:2]) == pytest.approx(0.5) and sum(w[2:]) == pytest.approx(0.5) and len(set(w[2:])) == 1
    assert R.record_weights(one[:2]) == [0.5, 0.5]  # exact speeds only (--noise 0)


@pytest.mark.parametrize("draws", [0, 9, 1.5, True])
def test_a_noise_draw_count_out_of_range_is_refused_before_any_search(draws):
    with pytest.raises(ValueError, match=f"noise draws must be an integer in 1-{R.MAX_NOISE_DRAWS}.*found"):
        R.pair_records("3", "2", "PFDS", noise_draws=draws)
    with pytest.raises(ValueError, match="noise draws must be an integer"):
        R.retune_jobs(["PFDS"], ["pid"], noise_draws=draws)


def test_a_search_on_more_draws_says_so_and_how_to_reproduce_it():
    found = _found(records=R.pair_records("5", "6", "PFUS", noise_draws=3))
    t = tuning_from_dict(tomllib.loads(R.pair_tuning_text("mimo_mpc", "PFUS", "5", "6", found, "2026-12-18")),
                         "mimo_mpc-pfus-5-6.toml")
    assert len(t.scenarios) == 8 and t.reproduce.endswith("--tune mimo_mpc PFUS 5-6 --noise-draws 3")
    assert "3 times more with white noise of 2 rpm" in t.procedure and "half each" in t.procedure
    assert R.retune_jobs(["PFDS"], ["pid"], noise_draws=3)[0]["noise_draws"] == 3
