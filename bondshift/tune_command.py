"""``bondshift tune``: one controller tuned for one shift of any gearbox, by the procedure of the shipped tunings.

The shipped tunings (``shift_control/tunings/*.toml``) were each found by one procedure
(:func:`bondshift.results.tune_pair`): :func:`shift_control.tuning.log_search` over a log10 box of the
controller's settings (:func:`bondshift.results.pair_box`), starting from the type's base tuning
(:data:`bondshift.results.BASE_TUNINGS`), on the mean of :func:`bondshift.experiments.tuning_cost` over the
shift at two operating points (:data:`bondshift.results.POINTS`).  This command runs the same procedure
for a shift the package has no tuning of -- a gearbox file of the user's, another operating point -- and
writes the result as a tuning file: a calibration file (:mod:`bondshift.calibration`) with its record in
``[tuning]`` (what was searched, the cost reached, the command that reproduces it), which
``bondshift simulate --calibration FILE`` and ``bondshift compare --calibration FILE`` apply.

The cost is :func:`shift_control.tuning.shift_cost` (lower is better): peak jerk / 5 m/s^3 + clutch
energy / 3.5 kJ + RMS speed tracking / 5 rad/s + the squared relative miss of the speed-phase target
(0.4 s in a POUS, the feasible profile's duration otherwise) over 0.2, + 10 per constraint-violation
sample and + 10 for a shift that did not complete.  The shipped default tuning's cost on the same
operating points is measured first (``default_cost``), so the result says what the search gained.
"""

from __future__ import annotations

import datetime
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from shift_control.phases import ShiftType

from .results import POINTS, TUNING_NOISE_RPM, Point

__all__ = ["TUNABLE", "TuneError", "TuneRequest", "all_requests", "parse_point", "run_tune", "skip_shifts",
           "tune_request", "tuning_file_text"]

TUNABLE = ("pid", "mpc", "mimo_mpc")
"""The controller ids ``bondshift tune`` searches: those with a shipped tuning in every type to start from (the
pair tunings' :data:`~bondshift.results.BASE_TUNINGS` for ``pid`` and ``mimo_mpc``, the type tunings for the SISO
``mpc``; the ramp has no search)."""


USER_NOTE = ("# Written by bondshift tune; apply it with bondshift simulate --calibration FILE or bondshift compare "
             "--calibration FILE.")
"""The second comment line of a file ``bondshift tune`` writes."""


class TuneError(ValueError):
    """A tuning request that cannot run (the option, what was expected and what was found)."""


@dataclass(frozen=True)
class TuneRequest:
    """One search: ``controller`` on the shift ``from_gear`` -> ``to_gear`` of ``gearbox`` at ``points``.

    Attributes
    ----------
    controller
        ``pid``, ``mpc`` or ``mimo_mpc`` (:data:`TUNABLE`).
    from_gear, to_gear
        The shift.
    shift_type
        Its type (POUS, PODS, PFUS, PFDS).
    gearbox
        A library name or a gearbox file ("" the thesis' seven-speed).
    points
        The operating points the cost is averaged over (each: engine speed [rpm], torque [N m] or coasting).
    n_screen, max_evaluations
        The search's screened points (x0 and Sobol) and its evaluations in all.
    noise_rpm
        White noise on every speed the controller reads [rpm, 1 sigma]: each point runs on exact speeds and once
        more with it, a draw of its own (default :data:`bondshift.results.TUNING_NOISE_RPM`, a real sensor's, as
        the shipped tunings are found; 0: exact speeds only).
    noise_draws
        How many noisy runs per point (each a draw of its own; their mean weighs as much as the exact run's,
        :func:`bondshift.results.record_weights`).
    """

    controller: str
    from_gear: str
    to_gear: str
    shift_type: ShiftType
    gearbox: str
    points: tuple[Point, ...]
    n_screen: int = 16
    max_evaluations: int = 80
    noise_rpm: float = TUNING_NOISE_RPM
    noise_draws: int = 1

    @property
    def name(self) -> str:
        """``zf-8hp70-pous-6-7``: the tuning's name (its key, and the file's stem, is ``<controller>-<name>``)."""
        return f"{self.gearbox_name}-{self.shift_type.value.lower()}-{self.from_gear}-{self.to_gear}"

    @property
    def key(self) -> str:
        """``mimo_mpc-zf-8hp70-pous-6-7``."""
        return f"{self.controller}-{self.name}"

    @property
    def gearbox_name(self) -> str:
        """The gearbox's own name (a file's ``name``)."""
        from gearbox_models.gearboxes import as_gearbox

        return as_gearbox(self.gearbox or None).name


def parse_point(text: str) -> Point:
    """``"2500:250"`` (engine speed [rpm] : torque [N m]) or ``"3500:coast"`` (pedal released) -> :class:`Point`.

    Raises
    ------
    TuneError
        For anything else, or a speed that is not a positive number.
    """
    speed, sep, torque = str(text).partition(":")
    try:
        rpm = float(speed)
        value = None if torque.strip().lower() == "coast" else float(torque)
    except ValueError:
        rpm = value = math.nan
    if not sep or not (math.isfinite(rpm) and rpm > 0) or (value is not None and not math.isfinite(value)):
        raise TuneError(f"--point {text!r}: expected RPM:TORQUE (e.g. 2500:250) or RPM:coast (e.g. 3500:coast)")
    return Point(rpm, value)


def _request_problems(controller: str, n_screen: int, max_evaluations: int,
                      noise_rpm: float = TUNING_NOISE_RPM, noise_draws: int = 1) -> list[str]:
    """What is wrong with the parts of a request that every shift shares: the controller, the search budget and the
    sensor noise."""
    from .results import check_noise_draws

    problems = []
    try:
        check_noise_draws(noise_draws)
    except ValueError as exc:
        problems.append(f"--noise-draws: {exc}")
    if isinstance(noise_rpm, bool) or not isinstance(noise_rpm, (int, float)) or not 0 <= noise_rpm <= 100:
        problems.append(f"--noise must be a speed-sensor noise in [0, 100] rpm (1 sigma; a real sensor's is about "
                        f"2), found {noise_rpm!r}")
    if controller not in TUNABLE:
        problems.append(f"-c {controller!r}: tunings exist for {', '.join(TUNABLE[:-1])} and {TUNABLE[-1]} (the ramp "
                        "has no search)")
    for name, v, lo in (("--screen", n_screen, 1), ("--evaluations", max_evaluations, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            problems.append(f"{name} must be an integer >= {lo}, found {v!r}")
    if isinstance(n_screen, int) and isinstance(max_evaluations, int) and max_evaluations <= n_screen:
        problems.append(f"--evaluations {max_evaluations} must be above --screen {n_screen} (the screening is part "
                        "of the search, Nelder-Mead the rest)")
    return problems


def tune_request(controller: str, shift: str, *, shift_type: str | None = None, gearbox: str = "",
                 points: Sequence[str] = (), n_screen: int = 16, max_evaluations: int = 80,
                 noise_rpm: float = TUNING_NOISE_RPM, noise_draws: int = 1) -> TuneRequest:
    """Check a tuning request before any simulation; every problem found is reported at once.

    Without ``points`` the type's two operating points of experiment 6 (:data:`bondshift.results.POINTS`) are
    used, the type being ``shift_type`` or, without it, the power-on type of the shift's direction.  With
    ``points`` the type is what they give (``compare``'s rule: a positive torque is power-on, ``coast`` power-off)
    and must be one type for all of them (and ``shift_type``'s, when given).

    Raises
    ------
    TuneError
        Naming each bad option (an id that has no tunings, a malformed shift or point, points of two types, a
        type the shift's direction or the points contradict, a search budget out of range).
    ValueError
        The gearbox's own errors (unknown gear, a shift that is not a single swap).
    """
    from .scenario_file import parse_shift

    problems = _request_problems(controller, n_screen, max_evaluations, noise_rpm, noise_draws)
    try:
        a, b = parse_shift(shift)
    except ValueError as exc:
        raise TuneError("; ".join([*problems, f"--shift: {exc}"])) from None
    kind = None
    if shift_type is not None:
        try:
            kind = ShiftType(str(shift_type).upper())
        except ValueError:
            problems.append(f"--type {shift_type!r}: expected one of {', '.join(t.value for t in ShiftType)}")
    parsed = []
    for p in points:
        try:
            parsed.append(parse_point(p))
        except TuneError as exc:
            problems.append(str(exc))
    if problems:
        raise TuneError("; ".join(problems))
    from .results import scenario_of

    up = scenario_of(a, b, Point(2500.0, 100.0), gearbox).upshift  # the gearbox's errors (unknown gear) here
    if kind is not None and kind.is_upshift != up:
        word = {True: "an upshift", False: "a downshift"}
        raise TuneError(f"--type {kind.value}: the shift {a}-{b} is {word[up]}, {kind.value} {word[kind.is_upshift]}")
    if not parsed:
        kind = kind or (ShiftType.POUS if up else ShiftType.PODS)
        parsed = list(POINTS[kind])
    types = {p: scenario_of(a, b, p, gearbox).shift_type for p in parsed}
    found = sorted({t.value for t in types.values()})
    if len(found) > 1 or (kind is not None and found != [kind.value]):
        listed = ", ".join(f"{p.label()} is a {t.value}" for p, t in types.items())
        want = f" and --type {kind.value}" if kind is not None else ""
        raise TuneError(f"--point: the operating points must give one shift type{want}: {listed}")
    kind = next(iter(types.values()))
    _check_engine_range(a, b, parsed, gearbox)
    return TuneRequest(controller, a, b, kind, gearbox, tuple(parsed), n_screen, max_evaluations, float(noise_rpm),
                       noise_draws)


def _check_engine_range(a: str, b: str, points: Sequence[Point], gearbox: str) -> None:
    """Refuse a power-on point whose torque the engine cannot give over the shift's speeds (its full load there)."""
    from .results import scenario_of
    from .scenarios import full_load_limit

    bad = []
    for p in points:
        if p.engine_torque is None or p.engine_torque <= 0:
            continue
        limit = full_load_limit(scenario_of(a, b, p, gearbox))
        if p.engine_torque > limit:
            bad.append(f"{p.label()} (full load down to {limit:.0f} N m over the {a}-{b}'s engine speeds)")
    if bad:
        raise TuneError(f"--point: the engine cannot hold the torque through the shift at {'; '.join(bad)}; give a "
                        "lower torque or a higher speed, e.g. --point 3000:200")


def _records(req: TuneRequest) -> list[dict]:
    from .results import scenario_of, with_noise

    out = []
    for p in req.points:
        sc = scenario_of(req.from_gear, req.to_gear, p, req.gearbox)
        out.append({"from_gear": req.from_gear, "to_gear": req.to_gear, "engine_speed_rpm": p.engine_speed_rpm,
                    "engine_torque": round(sc.engine_torque, 4), "duration": sc.duration})
    return with_noise(out, req.noise_rpm, req.noise_draws)  # each point exact and with the sensors' noise


def chooses_path(req: TuneRequest) -> bool:
    """Whether the search runs with and without the planned path and keeps the lower (the MIMO MPC in a PFUS, as
    :func:`bondshift.results.retune_jobs` tunes the shipped ones)."""
    return req.controller == "mimo_mpc" and req.shift_type is ShiftType.PFUS


def run_tune(req: TuneRequest, progress: Callable[[int, float, float], None] | None = None) -> dict:
    """Run the search of ``req`` from the shift's default tuning; what :func:`bondshift.results.tune_pair` returns.

    The start and every setting not searched are the shipped default tuning of the shift (what runs without a
    calibration, :func:`shift_control.tunings.default_tuning`: the pair's own where the package has one, else
    the type's), so the search improves on what the shift runs today.  Its cost on the same points is
    ``default_cost``; where the search's rounded result is not below it, the result keeps the default's values
    and cost (``improved`` False) -- a tuning file never holds settings worse than the ones it replaces.
    The MIMO MPC's search in a PFUS runs with and without its planned path and keeps the lower
    (:func:`chooses_path`; twice the evaluations); elsewhere the default's path choice is kept.
    The kept values are run once more at every point (:func:`_check_runs`): a shift that does not complete is a
    :class:`TuneError`, violations go into ``violations``.  ``progress(evaluations, cost, best)`` is called after
    each evaluation.  The result adds ``violations``, ``default_name``, ``default_cost``, ``improved``,
    ``request`` and ``name``.
    """
    from shift_control.tunings import default_tuning

    from .results import choosing_path, pair_box, pair_cost, search_start, search_tuning

    default = default_tuning(req.controller, req.shift_type, gearbox=req.gearbox_name,
                             shift=(req.from_gear, req.to_gear))
    box = pair_box(req.controller, req.shift_type)
    records = _records(req)
    default_cost = pair_cost(req.controller, records, dict(default.values), req.gearbox, default.planned)
    state = {"n": 0, "best": default_cost}
    if progress is not None:
        progress(0, default_cost, default_cost)

    def report(values, cost):
        state["n"] += 1
        state["best"] = min(state["best"], cost)
        if progress is not None:
            progress(state["n"], cost, state["best"])

    def search(planned: bool) -> dict:
        return search_tuning(req.controller, records, default, box, search_start(req.controller, box, default),
                             gearbox=req.gearbox, planned=planned, n_screen=req.n_screen,
                             max_evaluations=req.max_evaluations, progress=report)

    if chooses_path(req):  # the shipped procedure: the MIMO MPC's coast-upshift path is a choice of the search
        found = choosing_path(search)
    else:
        found = search(default.planned)
    if not math.isfinite(found["cost"]):
        raise TuneError(f"the search of {req.key} ended on a cost that is not finite ({found['cost']!r}); no file "
                        "is written")
    improved = found["cost"] < default_cost
    if not improved:
        found = {**found, "values": dict(default.values), "cost": default_cost, "planned": default.planned}
        found.pop("other", None)
    violations = _check_runs(req, records, found)
    return {**found, "violations": violations, "default_name": default.key, "default_cost": default_cost,
            "improved": improved, "request": req, "name": req.key}


def _check_runs(req: TuneRequest, records: Sequence[dict], found: dict) -> list[str]:
    """Refuse a result whose shifts did not do their job: at each point the kept values must complete the shift.

    The cost of an incomplete shift (+10) is a number like any other; a tuning file must not hold one as if it
    were a tuning.  Constraint violations (+10 a sample in the cost) are not a failure of the shift: they are
    returned, one line per point, for the summary and the file's record.

    Raises
    ------
    TuneError
        Naming each point whose shift did not complete, and why.
    """
    from shift_control.tunings import objects

    from .experiments import evaluate
    from .results import TARGET, tuning_scenario

    obj = objects(req.controller, found["values"])
    if req.controller == "mimo_mpc" and not found.get("planned", True):
        obj["trajectory"] = False
    bad, violations = [], []
    for record in records:
        m = evaluate(req.controller, tuning_scenario(record, req.gearbox), TARGET, **obj)
        where = f"{record['engine_speed_rpm']:g} rpm / {record['engine_torque']:g} N m"
        if not (m["oncoming_locked"] and m["offgoing_released"] and m.get("completed", True)):
            bad.append(f"{where}: {m.get('failure_reason') or 'the shift did not complete'}")
        elif m["constraint_violations"]:
            violations.append(f"{m['constraint_violations']} constraint-violation samples at {where}")
    if bad:
        raise TuneError(f"the best {req.controller} settings for the {req.from_gear}->{req.to_gear} "
                        f"{req.shift_type.value} of {req.gearbox_name} do not complete the shift at "
                        f"{'; '.join(bad)}; no file is written (try other --point values or a larger --evaluations)")
    return violations


def reproduce_command(req: TuneRequest) -> str:
    """The ``bondshift tune`` command line that runs ``req`` again."""
    points = " ".join(f"--point {p.engine_speed_rpm:g}:{'coast' if p.engine_torque is None else f'{p.engine_torque:g}'}"
                      for p in req.points)
    gearbox = f" --gearbox {gearbox_reference(req.gearbox)}" if req.gearbox else ""
    budget = "" if (req.n_screen, req.max_evaluations) == (16, 80) else (
        f" --screen {req.n_screen} --evaluations {req.max_evaluations}")
    noise = f" --noise {req.noise_rpm:g}" if req.noise_rpm != TUNING_NOISE_RPM else ""
    noise += f" --noise-draws {req.noise_draws}" if req.noise_draws != 1 else ""
    return (f"bondshift tune -c {req.controller} --shift {req.from_gear}-{req.to_gear} --type {req.shift_type.value}"
            f"{gearbox} {points}{budget}{noise}")


def gearbox_reference(gearbox: str) -> str:
    """How a tuning file names ``gearbox``: a library gearbox by its name, a gearbox file by its absolute path (so
    the file reads from any working directory)."""
    from gearbox_models.gearboxes import GEARBOXES

    if not gearbox or gearbox in GEARBOXES:
        return gearbox or "seven-speed"
    return str(Path(gearbox).resolve())


def tuning_file_text(found: dict, date: str | None = None) -> str:
    """The tuning file of a :func:`run_tune` result (the shipped tunings' layout, exact for its shift and type)."""
    from .results import COST_TEXT, choice_text, noise_text, search_text, tuning_text

    req: TuneRequest = found["request"]
    points = " and ".join(p.label() for p in req.points)
    procedure = (
        f"plant: the {req.from_gear} -> {req.to_gear} {req.shift_type.value} of the {req.gearbox_name} at {points} "
        "on the full powertrain (Coulomb friction, hydraulic actuators, dt 10 ms, simulated time "
        f"bondshift.shift_types.simulated_duration{noise_text(found['records'])}); {COST_TEXT}, mean over the points; "
        f"{search_text(found, 'bondshift tune (bondshift.tune_command.run_tune)')}.  The shipped default of this "
        f"shift, {found['default_name']}.toml, costs {found['default_cost']:.4f} on the same points"
        + ("." if found["improved"] else "; the search's best did not improve on it, so its values are kept.")
        + "".join(f"  With these values: {v}." for v in found.get("violations", ()))
        + choice_text(found))
    return tuning_text(req.controller, req.name, req.shift_type, {**found, "gearbox": gearbox_reference(req.gearbox)},
                       date or datetime.date.today().isoformat(), pair=True, reproduce=reproduce_command(req),
                       procedure=procedure, note=USER_NOTE)


def evaluations_of(req: TuneRequest) -> int:
    """Cost evaluations of ``req`` in all: the default's, then the search's (twice where it chooses the path)."""
    return 1 + req.max_evaluations * (2 if chooses_path(req) else 1)


def default_path(req: TuneRequest) -> str:
    """``mimo_mpc-zf-8hp70-pous-6-7.toml`` in the working directory."""
    return f"{req.key}.toml"


def summary_line(found: dict, path: str) -> str:
    """What a tuning run reached, against the shipped default, and where it went."""
    req: TuneRequest = found["request"]
    points = " and ".join(p.label() for p in req.points)
    gain = found["cost"] / found["default_cost"] if found["default_cost"] > 0 else math.nan
    kept = "" if found["improved"] else " (the search found nothing better: the default's values kept)"
    kept += "".join(f"; {v}" for v in found.get("violations", ()))
    return (f"{req.controller} on the {req.from_gear}->{req.to_gear} {req.shift_type.value} of {req.gearbox_name} at "
            f"{points}: cost {found['cost']:.4f} against {found['default_cost']:.4f} of the shipped "
            f"{found['default_name']} ({gain:.2f} x){kept}, {found['n_evaluations']} evaluations in "
            f"{found['wall_s']:.0f} s; wrote {path}")


def document(found: dict, path: str) -> dict:
    """The ``--json`` document of a tuning run."""
    req: TuneRequest = found["request"]
    return {"controller": req.controller, "shift": f"{req.from_gear}-{req.to_gear}", "type": req.shift_type.value,
            "gearbox": req.gearbox_name, "points": [{"engine_speed_rpm": p.engine_speed_rpm,
                                                     "engine_torque": p.engine_torque} for p in req.points],
            "cost": found["cost"], "default_cost": found["default_cost"], "default": found["default_name"],
            "improved": found["improved"], "violations": list(found.get("violations", ())),
            "values": found["values"], "evaluations": found["n_evaluations"], "wall_time_s": found["wall_s"],
            "file": path, "reproduce": reproduce_command(req)}


ALL_TYPES = {True: (ShiftType.POUS, ShiftType.PFUS), False: (ShiftType.PODS, ShiftType.PFDS)}
"""The types a tuning of every shift covers per direction (upshift: True): power-on and power-off."""


def all_requests(controller: str, *, gearbox: str = "", n_screen: int = 16, max_evaluations: int = 80,
                 skips: bool = False, noise_rpm: float = TUNING_NOISE_RPM, noise_draws: int = 1
                 ) -> tuple[list[TuneRequest], list[str]]:
    """The requests of ``tune --all``: every shift between neighbouring forward gears, up and down, in both types.

    With ``skips`` also every shift that skips gears and is a single swap (:func:`skip_shifts`: the seven-speed's
    7 -> 5, the 8HP's 8 -> 6), in gear order after the neighbouring ones.  Each at its type's two operating points
    (:data:`bondshift.results.POINTS`).  A shift the request's checks refuse (not a single swap, a torque the engine
    cannot hold through it) is left out with its reason.

    Returns
    -------
    (requests, skipped)
        The :class:`TuneRequest` of each shift and type, and one line per shift left out.

    Raises
    ------
    TuneError
        For a controller without tunings or a bad budget (the checks every request shares).
    """
    from gearbox_models.gearboxes import as_gearbox

    problems = _request_problems(controller, n_screen, max_evaluations, noise_rpm, noise_draws)
    if problems:  # the same for every shift: the request itself is wrong
        raise TuneError("; ".join(problems))
    gb = as_gearbox(gearbox or None)
    gears = list(gb.forward_gears)
    pairs = [p for a, b in itertools.pairwise(gears) for p in ((a, b), (b, a))]
    if skips:
        pairs += skip_shifts(gb)
    requests, skipped = [], []
    for x, y in pairs:
        for kind in ALL_TYPES[gears.index(x) < gears.index(y)]:
            try:
                requests.append(tune_request(controller, f"{x}-{y}", shift_type=kind.value, gearbox=gearbox,
                                             n_screen=n_screen, max_evaluations=max_evaluations,
                                             noise_rpm=noise_rpm, noise_draws=noise_draws))
            except TuneError as exc:
                skipped.append(f"{x}-{y} {kind.value}: {exc}")
            except ValueError as exc:  # the gearbox's: not a single swap
                skipped.append(f"{x}-{y} {kind.value}: {' '.join(str(exc).split())}")
    return requests, skipped


def skip_shifts(gearbox) -> list[tuple[str, str]]:
    """Every shift of ``gearbox`` (a :class:`~gearbox_models.gearbox.Gearbox`) between forward gears that are not
    neighbours and that one element swap makes (:func:`gearbox_models.shift_table.shift_elements_of_shift`), as
    ``(from, to)`` in gear order: the upshifts of each gear, then its downshifts."""
    from gearbox_models.shift_table import shift_elements_of_shift

    gears = list(gearbox.forward_gears)
    out = []
    for i, a in enumerate(gears):
        for j, b in enumerate(gears):
            if abs(i - j) < 2:
                continue
            try:
                shift_elements_of_shift(a, b, gearbox)
            except ValueError:  # two or more swaps: not a shift one clutch-to-clutch handover makes
                continue
            out.append((a, b))
    return sorted(out, key=lambda p: (gears.index(p[0]), gears.index(p[1]) < gears.index(p[0]),
                                      abs(gears.index(p[1]) - gears.index(p[0]))))


def _tune_task(req: TuneRequest) -> dict:
    """One request of ``tune --all`` in a Dask worker: :func:`run_tune` without progress (picklable result)."""
    return run_tune(req)


def run_tune_all(controller: str, gearbox: str, folder: str, n_screen: int, max_evaluations: int,
                 as_json: bool, *, workers: int = 1, scheduler: str | None = None, skips: bool = False,
                 noise_rpm: float = TUNING_NOISE_RPM, noise_draws: int = 1) -> str:
    """``bondshift tune --all``: every request of :func:`all_requests` run and written into ``folder``.

    ``skips``: the shifts that skip gears too (``--all --skips``); ``noise_rpm`` and ``noise_draws``: the sensors'
    noise in the cost (:class:`TuneRequest`).

    With ``workers`` > 1 the requests run on a Dask ``LocalCluster`` of that many single-threaded worker
    processes, with ``scheduler`` (``tcp://HOST:PORT``) on an existing cluster (its workers must see the
    gearbox file at the same path); each file is written by this process as its search ends.  A shift whose
    search fails (:func:`run_tune`'s :class:`TuneError`: its shift did not complete) is left out with its reason
    and the others go on.  Returns the text to print: a table (shift, type, cost against the default's, file)
    and the shifts left out, or with ``as_json`` the list of each run's :func:`document` plus ``skipped``.
    """
    import json

    requests, skipped = all_requests(controller, gearbox=gearbox, n_screen=n_screen, max_evaluations=max_evaluations,
                                     skips=skips, noise_rpm=noise_rpm, noise_draws=noise_draws)
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise TuneError(f"--write {folder}: with --all it is a folder for one file per shift, found a file")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise TuneError(f"--workers must be an integer >= 1, found {workers!r}")
    out.mkdir(parents=True, exist_ok=True)
    parallel = scheduler is not None or workers > 1
    results = (_on_dask(requests, workers, scheduler, as_json) if parallel
               else _in_turn(requests, as_json))
    order = {req.key: i for i, req in enumerate(requests)}
    written, failed = [], []
    for req, found in results:  # each file as its search ends; the table in shift order
        if isinstance(found, TuneError):
            failed.append((req, f"{req.from_gear}-{req.to_gear} {req.shift_type.value}: {found}"))
        else:
            written.append((req, found, str(_write(out, req, found))))
    written.sort(key=lambda x: order[x[0].key])
    skipped = skipped + [line for _, line in sorted(failed, key=lambda x: order[x[0].key])]
    docs, lines = [], []
    for req, found, path in written:
        docs.append(document(found, path))
        kept = "" if found["improved"] else "  (default kept)"
        lines.append(f"{req.from_gear}->{req.to_gear:3s} {req.shift_type.value}  cost {found['cost']:8.4f} against "
                     f"{found['default_cost']:8.4f} of {found['default_name']}{kept}  {path}")
    if as_json:
        return json.dumps({"runs": docs, "skipped": skipped}, indent=2, allow_nan=False)
    tail = [f"left out: {s}" for s in skipped]
    return "\n".join([f"{controller} on every shift of {requests[0].gearbox_name if requests else gearbox}: "
                      f"{len(requests)} tunings", *lines, *tail])


def _write(folder: Path, req: TuneRequest, found: dict) -> Path:
    from .files import write_text_atomic

    return write_text_atomic(folder / f"{req.key}.toml", tuning_file_text(found))


def _in_turn(requests: Sequence[TuneRequest], as_json: bool):
    """Each request's search in this process, in order, with one progress bar of the evaluations."""
    from .progress import evaluation_progress

    total = sum(evaluations_of(r) for r in requests)
    with evaluation_progress(total, enabled=False if as_json else None) as progress:
        done = 0
        for req in requests:
            try:
                found = run_tune(req, lambda n, cost, best, done=done: progress(done + n, cost, best))
            except TuneError as exc:  # this shift's search failed: the others go on
                found = exc
            done += evaluations_of(req)
            yield req, found


def _on_dask(requests: Sequence[TuneRequest], workers: int, scheduler: str | None, as_json: bool):
    """Each request's search as a Dask task (a ``LocalCluster`` of ``workers``, or ``scheduler``), as they end."""
    from distributed import as_completed

    from .progress import evaluation_progress
    from .sweep import start_dask, stop_dask

    client, cluster = start_dask(scheduler, workers)
    try:
        futures = {client.submit(_tune_task, req, pure=False): req for req in requests}
        with evaluation_progress(len(requests), enabled=False if as_json else None) as progress:
            best = math.inf
            for n, fut in enumerate(as_completed(futures), 1):
                try:
                    found = fut.result()  # a failed search raises here, with its own message
                except TuneError as exc:  # this shift's: the others go on
                    found = exc
                else:
                    best = min(best, found["cost"])
                progress(n, best, best)
                yield futures[fut], found
    finally:
        stop_dask(client, cluster)
