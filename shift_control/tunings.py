"""The tuned settings of the shift controllers: data files shipped in ``shift_control/tunings/``, loaded and checked.

Every stored tuning is a file ``shift_control/tunings/<id>[-<name>].toml`` in the calibration
format ``bondshift sweep --calibration`` writes (so ``bondshift cycle --calibration FILE``
and :func:`bondshift.calibration.load_calibration` read it as it is) plus a ``[tuning]``
table that says what the values are for, what they reached and how to get them again::

    version = 1
    source = "tuning pid-3-4"
    [tuning]
    controller = "pid"                       # a registry id (shift_control.registry)
    name = "3-4"                             # "default", or what distinguishes it
    gearbox = "seven-speed"                  # the gearbox of its shifts
    shift_types = []                         # the default of these shift types
    exact = true                             # the default of its [shifts] (this gearbox's)
    exact_types = ["POUS"]                   # ... in these shift types only (default: in every type)
    planned = true                           # mimo_mpc: false for the one without its trajectory
    cost = 2.8711                            # what the values reach (tests/test_tunings.py)
    durations = [0.3, 0.4, 0.5]              # target speed-phase durations of the cost
    scales = { peak_jerk = 5.0, energy = 3500.0, tracking = 5.0, duration_tolerance = 0.2 }
    date = "2026-12-13"
    procedure = "..."                        # the search, its box and budget
    reproduce = "python -m bondshift.experiments --tune"
    [[tuning.scenarios]]                     # the plant the cost is measured on
    from_gear = "3"
    to_gear = "4"
    engine_speed_rpm = 2500.0
    engine_torque = 250.0
    [shifts."3-4"]                           # the calibration entry: the values themselves
    controller = "pid"
    score = 2.8711
    runs = 3
    [shifts."3-4".settings]
    kp = 8.038

The **cost** is the mean of :func:`shift_control.tuning.shift_cost` (with the file's
``scales``) over every scenario and target duration, each run with the values on the full
powertrain (:func:`bondshift.experiments.tuning_cost`); ``tests/test_tunings.py`` reruns it
for every file and fails when it is not the stored one.

A file is checked when it is read: an unknown key, a missing one, a value of the wrong type
or out of its settings class's range is a :class:`TuningFileError` naming the file, the key
path and what is allowed.  :func:`default_tuning` picks the tuning of an id for a shift: the
``exact`` tuning of that gearbox's gear pair if there is one, else the one whose
``shift_types`` has the shift's type.

The old constants keep their names and now come from the files: :data:`SHIFT_SETTINGS`,
:data:`PID_GAINS` (``pid-3-4``), :data:`DEFAULT_GAINS` (``pid``: every shift type),
:data:`MPC_TUNING` (``mpc``), :data:`MIMO_MPC_TUNING` and :data:`MIMO_TRAJECTORY`
(``mimo_mpc``), :data:`MIMO_SPEED_PHASE_TUNING` (``mimo_mpc-speed-phase``),
:data:`MIMO_MPC_COMFORT_TUNING` / :data:`MIMO_COMFORT_TRAJECTORY` (``mimo_mpc-comfort``),
:data:`MIMO_MPC_LOW_HEAT_TUNING` / :data:`MIMO_LOW_HEAT_TRAJECTORY` /
:data:`LOW_HEAT_COST_ENERGY_SCALE` (``mimo_mpc-low-heat``), :data:`LOW_HEAT_PID_GAINS`
(``pid-low-heat``), :data:`TRAJECTORY_PID_GAINS` / :data:`TRAJECTORY_PID_TRAJECTORY`
(``pid_trajectory``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from .errors import ShiftControlError
from .phases import ShiftType

__all__ = [
    "DEFAULT_GAINS",
    "LOW_HEAT_COST_ENERGY_SCALE",
    "LOW_HEAT_PID_GAINS",
    "MIMO_COMFORT_TRAJECTORY",
    "MIMO_LOW_HEAT_TRAJECTORY",
    "MIMO_MPC_COMFORT_TUNING",
    "MIMO_MPC_LOW_HEAT_TUNING",
    "MIMO_MPC_TUNING",
    "MIMO_SPEED_PHASE_TUNING",
    "MIMO_TRAJECTORY",
    "MPC_TUNING",
    "PID_GAINS",
    "SHIFT_SETTINGS",
    "TRAJECTORY_PID_GAINS",
    "TRAJECTORY_PID_TRAJECTORY",
    "TUNINGS_DIR",
    "Tuning",
    "TuningFileError",
    "all_tunings",
    "default_tuning",
    "load_tuning",
    "objects",
    "tuning",
]

TUNINGS_DIR = Path(__file__).with_name("tunings")
"""The folder of the shipped tuning files (package data)."""


class TuningFileError(ShiftControlError):
    """A tuning file that does not fit (one line: the file, the key path, what is allowed)."""


# ============================================================================== the record
@dataclass(frozen=True)
class Tuning:
    """One stored tuning (a file of :data:`TUNINGS_DIR`).

    Attributes
    ----------
    controller, name
        Registry id and the tuning's name (``"default"`` or e.g. ``"comfort"``).
    values
        Setting name -> value (:func:`shift_control.registry.setting_types`); the settings
        not given keep their classes' defaults.
    gearbox
        The gearbox of its shifts (a library name).
    shift_types
        The shift types it is the default of.
    shifts
        The gear pairs it was tuned on (``(from, to)``); with ``exact`` also its defaults.
    exact
        Whether it is the default of its ``shifts`` on ``gearbox``.
    exact_types
        The shift types in which it is the default of its ``shifts`` (empty: every type; a gear
        pair occurs in two types, e.g. the 3 -> 4 as a POUS and as a PFUS).
    cost
        The cost the values reach (see the module docstring).
    scales
        :class:`~shift_control.tuning.CostScales` fields of the cost.
    durations
        Target speed-phase durations [s] of the cost.
    scenarios
        Operating points of the cost: ``from_gear``, ``to_gear``, ``engine_speed_rpm``,
        ``engine_torque`` (a power-off shift's is the coast torque) and optionally ``friction``,
        ``duration`` (the simulated time [s]; default the scenario's), ``speed_noise_rpm`` (white
        noise on every speed the controller reads [rpm, 1 sigma]; default none) and ``noise_draw``
        (which draw of it, :attr:`bondshift.scenarios.ShiftScenario.noise_draw`).
    date, procedure, reproduce
        When and how it was found, and the command that finds it again.
    planned
        False for a tuning of ``mimo_mpc`` without its planned trajectory (``planned = false``:
        :func:`shift_control.registry.build` then runs it with ``trajectory=False``).
    path
        The file.
    """

    controller: str
    name: str
    values: Mapping[str, Any]
    gearbox: str
    shift_types: tuple[ShiftType, ...]
    shifts: tuple[tuple[str, str], ...]
    exact: bool
    cost: float
    scales: Mapping[str, float]
    durations: tuple[float, ...]
    scenarios: tuple[Mapping[str, Any], ...]
    date: str = ""
    procedure: str = ""
    reproduce: str = ""
    planned: bool = True
    exact_types: tuple[ShiftType, ...] = ()
    path: Path = field(default=Path(), compare=False)

    @property
    def input_torque_range(self) -> tuple[float, float] | None:
        """``(lowest, highest)`` magnitude of the engine torque of its scenarios [N m]; None without scenarios."""
        torques = [abs(float(sc["engine_torque"])) for sc in self.scenarios if "engine_torque" in sc]
        return (min(torques), max(torques)) if torques else None

    @property
    def key(self) -> str:
        """``"<id>"`` for a default tuning, else ``"<id>-<name>"`` (the file's stem)."""
        return self.controller if self.name == "default" else f"{self.controller}-{self.name}"

    def objects(self) -> dict[str, Any]:
        """The settings objects of :func:`shift_control.registry.build` (``settings``, ``gains``, ...)."""
        return objects(self.controller, self.values)


TOP_KEYS = ("version", "source", "objectives", "weights", "shifts", "tuning")
TUNING_KEYS = ("controller", "name", "gearbox", "shift_types", "exact", "exact_types", "planned", "cost", "durations",
               "scales", "scenarios", "date", "procedure", "reproduce")
SHIFT_KEYS = ("controller", "score", "runs", "settings")
SCENARIO_KEYS = ("from_gear", "to_gear", "engine_speed_rpm", "engine_torque", "friction", "duration",
                 "speed_noise_rpm", "noise_draw")
SCALE_KEYS = ("peak_jerk", "energy", "tracking", "duration_tolerance")


def _fail(where: str, message: str):
    raise TuningFileError(f"{where}: {message}")


def _keys(table: Any, allowed: tuple[str, ...], where: str, required: tuple[str, ...] = ()) -> Mapping:
    if not isinstance(table, Mapping):
        _fail(where, f"expected a table, found {table!r}")
    for k in table:
        if k not in allowed:
            _fail(f"{where}.{k}" if where else k, f"unknown key; allowed: {', '.join(allowed)}")
    for k in required:
        if k not in table:
            _fail(f"{where}.{k}" if where else k, "missing")
    return table


def _number(v: Any, where: str, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and not v > 0):
        _fail(where, f"expected a {'positive ' if positive else ''}finite number, found {v!r}")
    return float(v)


def _text(v: Any, where: str) -> str:
    if not isinstance(v, str):
        _fail(where, f"expected a string, found {v!r}")
    return v


def _gear_pair(name: str, where: str) -> tuple[str, str]:
    parts = str(name).replace("->", "-").split("-")
    if len(parts) != 2 or not all(p.strip() for p in parts):
        _fail(where, f"a shift is written FROM-TO (e.g. '3-4'), found {name!r}")
    return parts[0].strip(), parts[1].strip()


def tuning_from_dict(data: Any, name: str = "tuning") -> Tuning:
    """Validate tuning data read from a file (layout in the module docstring); ``name`` prefixes every message."""
    from gearbox_models.gearboxes import load_gearbox

    from .registry import ControllerSettingsError, UnknownControllerError, check_settings, controller_spec

    top = _keys(data, TOP_KEYS, f"{name}:", ("version", "tuning", "shifts"))
    where = f"{name}: "
    if top["version"] != 1:
        _fail(f"{where}version", f"must be 1, found {top['version']!r}")
    t = _keys(top["tuning"], TUNING_KEYS, f"{where}tuning", ("controller", "cost", "durations", "scenarios"))
    cid = t["controller"]
    try:
        controller_spec(cid)
    except UnknownControllerError as exc:
        _fail(f"{where}tuning.controller", str(exc))
    gearbox = _text(t.get("gearbox", "seven-speed"), f"{where}tuning.gearbox")
    try:
        table = load_gearbox(gearbox).table
    except ValueError as exc:
        _fail(f"{where}tuning.gearbox", " ".join(str(exc).split()))
    typed = {}
    for key in ("shift_types", "exact_types"):
        types = t.get(key, [])
        if not isinstance(types, list):
            _fail(f"{where}tuning.{key}", f"expected a list of {', '.join(s.value for s in ShiftType)}")
        typed[key] = []
        for i, s in enumerate(types):
            if s not in {x.value for x in ShiftType}:
                _fail(f"{where}tuning.{key}[{i}]", f"unknown shift type {s!r}; allowed: "
                      f"{', '.join(x.value for x in ShiftType)}")
            if ShiftType(s) not in controller_spec(cid).shift_types:
                _fail(f"{where}tuning.{key}[{i}]", f"{cid} does not run {s} shifts (shift_control.registry)")
            typed[key].append(ShiftType(s))
    shift_types = typed["shift_types"]
    exact, planned = t.get("exact", False), t.get("planned", True)
    for k, v in (("exact", exact), ("planned", planned)):
        if not isinstance(v, bool):
            _fail(f"{where}tuning.{k}", f"expected true or false, found {v!r}")
    cost = _number(t["cost"], f"{where}tuning.cost", positive=True)
    durations = t["durations"]
    if not isinstance(durations, list) or not durations:
        _fail(f"{where}tuning.durations", f"expected a non-empty list of target durations [s], found {durations!r}")
    durations = tuple(_number(d, f"{where}tuning.durations[{i}]", positive=True) for i, d in enumerate(durations))
    scales = _keys(t.get("scales", {}), SCALE_KEYS, f"{where}tuning.scales")
    scales = {k: _number(v, f"{where}tuning.scales.{k}", positive=True) for k, v in scales.items()}
    scenarios = t["scenarios"]
    if not isinstance(scenarios, list) or not scenarios:
        _fail(f"{where}tuning.scenarios", "expected a non-empty array of tables ([[tuning.scenarios]])")
    checked_scenarios = []
    for i, sc in enumerate(scenarios):
        w = f"{where}tuning.scenarios[{i}]"
        sc = dict(_keys(sc, SCENARIO_KEYS, w, ("from_gear", "to_gear", "engine_speed_rpm", "engine_torque")))
        for g in ("from_gear", "to_gear"):
            if str(sc[g]) not in table:
                _fail(f"{w}.{g}", f"unknown gear {sc[g]!r} of {gearbox}; gears are {', '.join(table)}")
            sc[g] = str(sc[g])
        sc["engine_speed_rpm"] = _number(sc["engine_speed_rpm"], f"{w}.engine_speed_rpm", positive=True)
        sc["engine_torque"] = _number(sc["engine_torque"], f"{w}.engine_torque")
        if "friction" in sc:
            sc["friction"] = _text(sc["friction"], f"{w}.friction")
        if "duration" in sc:
            sc["duration"] = _number(sc["duration"], f"{w}.duration", positive=True)
        if "speed_noise_rpm" in sc:
            sc["speed_noise_rpm"] = _number(sc["speed_noise_rpm"], f"{w}.speed_noise_rpm")
            if sc["speed_noise_rpm"] < 0:
                _fail(f"{w}.speed_noise_rpm", f"expected a noise level >= 0 rpm, found {sc['speed_noise_rpm']!r}")
        if "noise_draw" in sc:
            v = sc["noise_draw"]
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                _fail(f"{w}.noise_draw", f"expected an integer >= 0 (which draw of the sensor noise), found {v!r}")
        checked_scenarios.append(sc)
    texts = {k: _text(t.get(k, ""), f"{where}tuning.{k}") for k in ("name", "date", "procedure", "reproduce")}
    shifts = _keys(top["shifts"], tuple(top["shifts"]) if isinstance(top["shifts"], Mapping) else (),
                   f"{where}shifts")
    if not shifts:
        _fail(f"{where}shifts", 'no shifts: a tuning needs at least one [shifts."FROM-TO"] table')
    values = None
    pairs = []
    for pair, entry in shifts.items():
        w = f"{where}shifts.{pair}"
        a, b = _gear_pair(pair, w)
        for g in (a, b):
            if g not in table:
                _fail(w, f"unknown gear {g!r} of {gearbox}; gears are {', '.join(table)}")
        entry = _keys(entry, SHIFT_KEYS, w, ("controller",))
        if entry["controller"] != cid:
            _fail(f"{w}.controller", f"must be the tuning's controller {cid!r}, found {entry['controller']!r}")
        settings = dict(_keys(entry.get("settings", {}), tuple(entry.get("settings", {})), f"{w}.settings"))
        try:
            settings = check_settings(cid, settings)
            objects(cid, settings, where=f"{w}.settings.")
        except ControllerSettingsError as exc:
            message = str(exc)
            if message.startswith(f"{w}.settings"):
                raise TuningFileError(message) from None
            _fail(f"{w}.settings" + (f".{exc.key}" if exc.key else ""), message)
        if values is not None and settings != values:
            _fail(f"{w}.settings", "every shift of a tuning has the same settings (a tuning is one set of values)")
        values = settings
        pairs.append((a, b))
    return Tuning(cid, texts["name"] or "default", values, gearbox, tuple(shift_types), tuple(pairs), exact, cost,
                  scales, durations, tuple(checked_scenarios), texts["date"], texts["procedure"], texts["reproduce"],
                  planned, tuple(typed["exact_types"]))


def objects(controller_id: str, values: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """The settings objects of ``controller_id`` for ``values`` over its classes' defaults (range-checked)."""
    from .registry import _objects

    return _objects(controller_id, values, None, where)


def load_tuning(path: str | Path) -> Tuning:
    """Read and check one tuning file (``tomllib``; nothing in it is evaluated).

    Raises
    ------
    TuningFileError
        For an unreadable file or any key that does not fit (file, key path, what is allowed).
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise TuningFileError(f"{p.name}: cannot read: {' '.join(str(exc).split())}") from None
    t = tuning_from_dict(data, p.name)
    t = Tuning(**{**t.__dict__, "path": p})
    if p.stem != t.key:
        raise TuningFileError(f"{p.name}: the file of tuning {t.key!r} is named {t.key}.toml")
    return t


@cache
def all_tunings() -> dict[str, Tuning]:
    """Every shipped tuning, by :attr:`Tuning.key` (checked: one default per shift type and per exact shift).

    Raises
    ------
    TuningFileError
        For a bad file, or two tunings that are both the default of one (id, shift type) or
        (id, gearbox, shift).
    """
    out: dict[str, Tuning] = {}
    owner: dict[tuple, str] = {}
    for p in sorted(TUNINGS_DIR.glob("*.toml")):
        t = load_tuning(p)
        claims = [(t.controller, s) for s in t.shift_types]
        if t.exact:
            claims += [(t.controller, t.gearbox, *pair, s) for pair in t.shifts for s in (t.exact_types or ShiftType)]
        for c in claims:
            if c in owner:
                raise TuningFileError(f"{p.name}: {owner[c]}.toml is already the default of {c}")
            owner[c] = t.key
        out[t.key] = t
    return out


def tuning(controller_id: str, name: str = "default") -> Tuning:
    """The shipped tuning ``name`` of ``controller_id``.

    Raises
    ------
    TuningFileError
        When there is none (the message lists the id's tunings).
    """
    key = controller_id if name == "default" else f"{controller_id}-{name}"
    found = all_tunings().get(key)
    if found is None:
        have = [t.name for t in all_tunings().values() if t.controller == controller_id]
        raise TuningFileError(f"no tuning {name!r} of {controller_id}; it has: {', '.join(have) or 'none'}")
    return found


def default_tuning(controller_id: str, shift_type: ShiftType | str, *, gearbox: str | None = None,
                   shift: tuple[str, str] | None = None) -> Tuning:
    """The default tuning of ``controller_id`` for a shift: the ``exact`` one of ``shift`` in its type, else the type's.

    ``gearbox`` None is the library's default gearbox (the thesis' ``seven-speed``).

    Raises
    ------
    TuningFileError
        When the id has no tuning for the type (a supported type always has one:
        ``tests/test_registry.py``).
    """
    t = ShiftType(shift_type)
    tunings = [x for x in all_tunings().values() if x.controller == controller_id]
    if shift is not None:
        pair = (str(shift[0]), str(shift[1]))
        for x in tunings:
            if x.exact and x.gearbox == (gearbox or "seven-speed") and pair in x.shifts and (
                    not x.exact_types or t in x.exact_types):
                return x
    for x in tunings:
        if t in x.shift_types:
            return x
    raise TuningFileError(f"no default tuning of {controller_id} for {t.value} shifts in {TUNINGS_DIR}")


# ============================================================================== the old names
def _o(key: str) -> dict[str, Any]:
    t = all_tunings()[key]
    return t.objects()


SHIFT_SETTINGS = _o("pid-3-4")["settings"]
"""Shared levels, timing and reference of the closed-loop controllers on the 3 -> 4 (``pid-3-4``: landing slip 0.5)."""
PID_GAINS = _o("pid-3-4")["gains"]
"""The PID's gains on the thesis' 3 -> 4 power-on upshift (``pid-3-4.toml``: the head to head's PID)."""
DEFAULT_GAINS = _o("pid")["gains"]
"""The PID's gains on every other shift (``pid.toml``: tuned over 13 power-on shifts)."""
MPC_TUNING = _o("mpc")["tuning"]
"""SISO MPC tuning (``mpc.toml``)."""
MIMO_SPEED_PHASE_TUNING = _o("mimo_mpc-speed-phase")["tuning"]
"""Tuning of the speed-phase-only MIMO MPC (``mimo_mpc-speed-phase.toml``, no planned trajectory)."""
MIMO_MPC_TUNING = _o("mimo_mpc")["tuning"]
"""MIMO MPC tuning (``mimo_mpc.toml``)."""
MIMO_TRAJECTORY = _o("mimo_mpc")["trajectory"]
"""The MIMO MPC's planned shift (``mimo_mpc.toml``)."""
MIMO_MPC_COMFORT_TUNING = _o("mimo_mpc-comfort")["tuning"]
"""The MIMO MPC tuned on the first cost, energy scale 5 kJ (``mimo_mpc-comfort.toml``)."""
MIMO_COMFORT_TRAJECTORY = _o("mimo_mpc-comfort")["trajectory"]
"""The trajectory tuned with :data:`MIMO_MPC_COMFORT_TUNING`."""
MIMO_MPC_LOW_HEAT_TUNING = _o("mimo_mpc-low-heat")["tuning"]
"""The MIMO MPC tuned on a cost that weighs clutch heat 1.4 x the project's (``mimo_mpc-low-heat.toml``)."""
MIMO_LOW_HEAT_TRAJECTORY = _o("mimo_mpc-low-heat")["trajectory"]
"""The trajectory tuned with :data:`MIMO_MPC_LOW_HEAT_TUNING`."""
LOW_HEAT_COST_ENERGY_SCALE = all_tunings()["mimo_mpc-low-heat"].scales["energy"]
"""Energy scale [J] of the low-heat tuning cost (:class:`~shift_control.tuning.CostScales`; the project's is 3500 J)."""
LOW_HEAT_PID_GAINS = _o("pid-low-heat")["gains"]
"""The PID's gains on the low-heat cost (``pid-low-heat.toml``)."""
TRAJECTORY_PID_GAINS = _o("pid_trajectory")["gains"]
"""Gains of :class:`~shift_control.speed_laws.TrajectoryPIDLaw` (``pid_trajectory.toml``)."""
TRAJECTORY_PID_TRAJECTORY = _o("pid_trajectory")["trajectory"]
"""The trajectory tuned with :data:`TRAJECTORY_PID_GAINS` (``pid_trajectory.toml``)."""
