"""Scenario files: one shift, its operating point and the controllers to run, in TOML or YAML.

``bondshift simulate --scenario FILE`` and ``bondshift compare --scenario FILE`` read them;
options given on the command line override the file.  Example (``examples/scenario-3-4.toml``)::

    name = "3-4 power-on upshift, ramp against PID"

    [scenario]                    # ShiftScenario fields; left out: its defaults
    from_gear = "3"               # or: shift = "3-4"
    to_gear = "4"
    engine_speed_rpm = 2500
    engine_torque = 250           # [N m]
    grade = 0.0                   # [rad]
    duration = 3.0                # [s]
    dt = 0.01                     # [s], must divide the duration
    friction = "coulomb"          # coulomb, viscous, stribeck, karnopp
    hydraulic = true

    [controller]
    names = ["ramp", "pid"]       # a list, or one name as a string

    [controller.ramp]             # RampSettings fields
    t_speed = 0.4
    [controller.pid]              # PIDGains and PIDShiftSettings fields
    kp = 9.09
    speed_time = 0.4

The settings each controller takes are :data:`bondshift.compare.CONTROLLER_SETTINGS`; a table
may be given for a controller that ``names`` leaves out (it applies when that controller is
chosen on the command line).

Files are parsed with :mod:`tomllib`, ``yaml.safe_load`` or :mod:`json` (by suffix), as the
sweep specs of :func:`bondshift.sweep.load_spec` are: nothing in a file is evaluated.  Every
problem raises :class:`ScenarioFileError` naming the file, the key path (e.g.
``controller.pid.kp``) and what is allowed there.  Only names, types and the enumerated
values (gears, friction models, controllers) are checked here; ranges and the shift itself
(a single-step shift, the engine torque, dt dividing the duration) are for
:class:`~bondshift.scenarios.ShiftScenario`, the simulator and the settings dataclasses to
judge, so their rules live in one place.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

__all__ = [
    "CONTROLLER_KEYS",
    "SCENARIO_KEYS",
    "TOP_KEYS",
    "ScenarioFile",
    "ScenarioFileError",
    "load_scenario_file",
    "parse_shift",
]

TOP_KEYS = ("name", "description", "scenario", "controller")
"""Keys at the top level of a scenario file."""

CONTROLLER_KEYS = ("names",)
"""Keys of the ``[controller]`` table besides one settings table per controller."""

SUFFIXES = (".toml", ".yaml", ".yml", ".json")


def _scenario_keys() -> dict[str, type]:
    """``ShiftScenario`` field -> its type (``str``, ``float`` or ``bool``, from the defaults), plus ``shift``."""
    from .scenarios import ShiftScenario

    out: dict[str, type] = {"shift": str}
    for f in fields(ShiftScenario):
        if f.name != "params":
            d = f.default
            out[f.name] = bool if isinstance(d, bool) else str if isinstance(d, str) else float
    return out


SCENARIO_KEYS: dict[str, type] = _scenario_keys()
"""Keys of the ``[scenario]`` table and their types: the fields of ``ShiftScenario`` and ``shift``."""


class ScenarioFileError(ValueError):
    """A scenario file that cannot be used: missing, unparsable, an unknown key or a bad value.

    The message is one line, ``"<file>: <key path>: <problem>; allowed: ..."``.

    Attributes
    ----------
    path : str
        The file.
    key : str
        Dotted key path of the offending entry, e.g. ``"controller.pid.kp"`` (``""``: the file).
    allowed : tuple of str
        What would have been accepted there (keys or values; empty when not a choice).
    """

    def __init__(self, path: str | os.PathLike, key: str, problem: str, allowed: Sequence[str] = ()) -> None:
        self.path, self.key, self.allowed = str(path), key, tuple(str(a) for a in allowed)
        where = f"{self.path}: {key}: " if key else f"{self.path}: "
        tail = f"; allowed: {', '.join(self.allowed)}" if self.allowed else ""
        super().__init__(where + " ".join(problem.split()) + tail)


@dataclass(frozen=True)
class ScenarioFile:
    """A loaded, checked scenario file.

    Attributes
    ----------
    path : pathlib.Path
    name : str or None
        The file's ``name``.
    scenario : mapping of str to value
        The ``ShiftScenario`` fields the file sets (``shift`` already split into the gears).
    controllers : tuple of str
        The controllers named in ``controller.names`` (empty: none named).
    settings : mapping of str to mapping
        Controller name -> its settings, checked against :data:`bondshift.compare.CONTROLLER_SETTINGS`.
    """

    path: Path
    name: str | None = None
    scenario: Mapping[str, Any] = field(default_factory=dict)
    controllers: tuple[str, ...] = ()
    settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def shift_scenario(self, overrides: Mapping[str, Any] | None = None):
        """The :class:`~bondshift.scenarios.ShiftScenario` of the file, ``overrides`` (fields) taking precedence.

        Raises
        ------
        ValueError
            What ``ShiftScenario`` rejects (its own message: an unknown gear, a shift that is not
            single-step, ...).
        """
        from .scenarios import ShiftScenario

        return ShiftScenario(**{**self.scenario, **(overrides or {})})


# ----------------------------------------------------------------------------- reading
def _read(path: Path) -> Any:
    """The document in ``path``, parsed by its suffix (no code evaluated)."""
    if not path.is_file():
        raise ScenarioFileError(path, "", "no such file" if not path.exists() else "not a file")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ScenarioFileError(path, "", f"a scenario file is TOML, YAML or JSON, found suffix {suffix or 'none'!r}",
                                SUFFIXES)
    try:
        text = path.read_text(encoding="utf-8")
        if suffix == ".toml":
            return tomllib.loads(text)
        if suffix == ".json":
            return json.loads(text)
        import yaml

        return yaml.safe_load(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioFileError(path, "", f"cannot parse: {exc}") from None
    except Exception as exc:  # yaml.YAMLError without importing yaml up front
        if type(exc).__module__.startswith("yaml"):
            raise ScenarioFileError(path, "", f"cannot parse: {exc}") from None
        raise


def load_scenario_file(path: str | os.PathLike) -> ScenarioFile:
    """Read and check a scenario file (``.toml``, ``.yaml``/``.yml`` or ``.json``).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    ScenarioFile

    Raises
    ------
    ScenarioFileError
        A missing or unparsable file, an unknown key (the message lists the allowed ones), a
        value of the wrong type, an unknown gear, friction model or controller.
    """
    p = Path(path)
    data = _read(p)
    data = {} if data is None else data
    top = _table(p, data, "", TOP_KEYS)
    name = _string(p, top.get("name"), "name") if "name" in top else None
    if "description" in top:
        _string(p, top["description"], "description")
    scenario = _scenario(p, top.get("scenario", {}))
    controllers, settings = _controller(p, top.get("controller", {}))
    return ScenarioFile(p, name, scenario, controllers, settings)


# ----------------------------------------------------------------------------- checks
def _describe(value: Any) -> str:
    kind = {bool: "boolean", int: "integer", float: "number", str: "string", list: "list", dict: "table"}
    return f"{kind.get(type(value), type(value).__name__)} {value!r}"


def _table(path: Path, value: Any, key: str, allowed: Sequence[str]) -> dict[str, Any]:
    """``value`` as a table whose keys are all in ``allowed``."""
    if not isinstance(value, Mapping):
        raise ScenarioFileError(path, key or "(top level)", f"expected a table of keys, found {_describe(value)}",
                                allowed)
    for k in value:
        if k not in allowed:
            where = f"{key}.{k}" if key else str(k)
            raise ScenarioFileError(path, where, f"unknown key {k!r}", allowed)
    return dict(value)


def _string(path: Path, value: Any, key: str) -> str:
    if not isinstance(value, str):
        raise ScenarioFileError(path, key, f"expected a string, found {_describe(value)}")
    return value


def _choice(path: Path, value: str, key: str, allowed: Sequence[str], what: str) -> str:
    if value not in allowed:
        raise ScenarioFileError(path, key, f"unknown {what} {value!r}", allowed)
    return value


def parse_shift(text: str) -> tuple[str, str]:
    """``"3-4"`` or ``"3->4"`` -> ``("3", "4")``.

    Raises
    ------
    ValueError
        If ``text`` is not two gears joined by ``-`` or ``->``.
    """
    parts = text.replace("->", "-").split("-")
    if len(parts) != 2 or not all(s.strip() for s in parts):
        raise ValueError(f"a shift is written FROM-TO (e.g. '3-4'), found {text!r}")
    return parts[0].strip(), parts[1].strip()


def _gear(path: Path, value: Any, key: str, gears: Sequence[str]) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        value = str(value)  # from_gear = 3 means gear "3"
    return _choice(path, _string(path, value, key), key, list(gears), "gear")


def _gearbox_gears(path: Path, table: Mapping[str, Any]) -> tuple[str, ...]:
    """The gears of the file's gearbox (``scenario.gearbox``, a library name or a gearbox file; default the thesis')."""
    from gearbox_models.gearboxes import load_gearbox

    name = table.get("gearbox") or None
    if name is not None:
        name = _string(path, name, "scenario.gearbox")
        if not Path(name).is_absolute() and Path(name).suffix and (path.parent / name).is_file():
            name = str(path.parent / name)  # a gearbox file beside the scenario file
    try:
        return tuple(load_gearbox(name).table)
    except ValueError as exc:
        raise ScenarioFileError(path, "scenario.gearbox", str(exc)) from None


def _scalar(path: Path, value: Any, key: str, kind: type) -> Any:
    """``value`` checked to be of ``kind`` (float accepts integers; bool is never a number)."""
    if kind is bool:
        if not isinstance(value, bool):
            raise ScenarioFileError(path, key, f"expected true or false, found {_describe(value)}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ScenarioFileError(path, key, f"expected a finite number, found {_describe(value)}")
        return float(value)
    return _string(path, value, key)


def _scenario(path: Path, value: Any) -> dict[str, Any]:
    """The ``[scenario]`` table as ``ShiftScenario`` fields."""
    table = _table(path, value, "scenario", list(SCENARIO_KEYS))
    if "shift" in table and {"from_gear", "to_gear"} & set(table):
        raise ScenarioFileError(path, "scenario.shift", "give either shift or from_gear/to_gear, not both")
    out: dict[str, Any] = {}
    known = _gearbox_gears(path, table)
    for k, v in table.items():
        key = f"scenario.{k}"
        if k == "shift":
            try:
                gears = parse_shift(_string(path, v, key))
            except ValueError as exc:
                raise ScenarioFileError(path, key, str(exc)) from None
            out["from_gear"], out["to_gear"] = (_gear(path, g, key, known) for g in gears)
        elif k in ("from_gear", "to_gear"):
            out[k] = _gear(path, v, key, known)
        elif k == "gearbox":
            name = _string(path, v, key)
            beside = path.parent / name
            out[k] = str(beside) if Path(name).suffix and not Path(name).is_absolute() and beside.is_file() else name
        elif k == "friction":
            from gearbox_models.friction import FRICTION_MODELS

            out[k] = _choice(path, _string(path, v, key), key, list(FRICTION_MODELS), "friction model")
        else:
            out[k] = _scalar(path, v, key, SCENARIO_KEYS[k])
    return out


def _names(path: Path, value: Any, allowed: Sequence[str]) -> tuple[str, ...]:
    """``controller.names``: one name or a non-empty list of distinct names."""
    key = "controller.names"
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items:
        raise ScenarioFileError(path, key, f"expected a controller name or a non-empty list of them, found "
                                           f"{_describe(value)}", allowed)
    for i, n in enumerate(items):
        where = key if isinstance(value, str) else f"{key}[{i}]"
        _choice(path, _string(path, n, where), where, allowed, "controller")
    if len(set(items)) != len(items):
        raise ScenarioFileError(path, key, f"a controller is named twice in {items}")
    return tuple(items)


def _controller(path: Path, value: Any) -> tuple[tuple[str, ...], dict[str, dict[str, Any]]]:
    """The ``[controller]`` table: the names and each controller's checked settings."""
    from .compare import CONTROLLER_SETTINGS, ControllerSettingsError, check_settings, settings_objects

    known = list(CONTROLLER_SETTINGS)
    table = _table(path, value, "controller", [*CONTROLLER_KEYS, *known])
    names = _names(path, table["names"], known) if "names" in table else ()
    settings = {}
    for name in known:
        if name not in table:
            continue
        given = _table(path, table[name], f"controller.{name}", list(CONTROLLER_SETTINGS[name]))
        try:
            settings[name] = check_settings(name, given)
            settings_objects(name, settings[name])  # the dataclasses' range checks, now rather than mid-run
        except ControllerSettingsError as exc:
            key = f"controller.{name}" + (f".{exc.key}" if exc.key else "")
            raise ScenarioFileError(path, key, str(exc)) from None
    return names, settings
