"""Shift diagrams, overlays, Pareto plots and drive-cycle overviews (matplotlib only, no pyplot).

The figures are drawn as a transmission engineer reads a shift:

* :func:`shift_diagram` -- one controller's shift in seven stacked panels on a shared time axis:
  speeds [rpm] (input shaft, output shaft and the synchronous speeds of the old and the new
  gear, i.e. the output speed times each gear's ratio); slip speeds [rpm] (oncoming, offgoing,
  the controller's target); clutch torques [N m] per element as three lines: the controller's
  *command* (dotted), the actuator's *capacity* (dashed; it lags the command through the
  hydraulics) and the torque the element *transmits* (solid); engine torque with its full-load
  line [N m]; output torque [N m]; vehicle acceleration [m/s²]; the filtered jerk [m/s³].  The
  shift phases are shaded and labelled above the top panel, mode switches are thin vertical
  lines named after their element; legends sit to the right of the panels, outside the data.
* :func:`overlay` -- the same panels for several controllers, one colour each.  Lines of later
  controllers are drawn thinner and on top, so a controller whose curve coincides with another's
  stays visible as a thin line inside a wider one; a strip on top shows each controller's phases
  and mode switches (explained in the strip's own legend).
* :func:`pareto_figure` -- a sweep's objectives in words, one panel per operating point, the
  Pareto front of each operating point ringed.
* :func:`cycle_overview` -- pedal [%], gear and vehicle speed [km/h] of a drive cycle.
* :func:`save_figure` -- PNG (120 dpi) and SVG (text kept as text, so it is searchable).
* :func:`save_shift_figures` -- one diagram per controller plus, for two or more, the overlay;
  the jerk, acceleration and output-torque axes of all of them share one scale.

Which signal plays which role is given by a :class:`ShiftSignals`; :meth:`ShiftSignals.for_elements`
fills in the names of the tidy shift results (``w_<el>``, ``tau_<el>``, ``cap_<el>``, ``cmd_<el>``,
``w_turbine_rpm``, ``w_output_rpm``, ``tau_engine``, ``tau_engine_full_load``, ``tau_shaft``,
``a_vehicle``; templates can be changed) and :meth:`ShiftSignals.available` drops the roles a
record lacks.  The title names the operating point when the results' metadata has one
(``operating_point`` and ``gear_ratios``, as :func:`bondshift.scenarios.run_shift` records them).

Units
-----
Values are converted from the unit recorded in the results: speeds to rpm (from ``rad/s``,
``rpm``, ``1/min``), torques to N m (from ``N*m``, ``N m``, ``Nm``, ``kN*m``), vehicle speed to
km/h (from ``m/s``, ``km/h``), pedal to % (from a fraction ``""``/``"1"``/``"-"`` or ``%``).  An
empty unit means SI (the simulator's convention: rad/s, N m, m/s, m/s²).  Any other unit raises
a :class:`PlotError`, so a label never lies about its unit.

The figures are :class:`matplotlib.figure.Figure` objects made without pyplot: nothing is
registered with a GUI backend, nothing needs a screen, and a figure is freed when it is no
longer referenced.  Jupyter displays them as usual.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, fields, replace
from os import PathLike
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator
from matplotlib.transforms import blended_transform_factory

from simulator.results import Results

__all__ = [
    "CONTROLLER_COLOURS",
    "CYCLE_FIGSIZE",
    "DPI",
    "METRIC_LABELS",
    "OVERLAY_FIGSIZE",
    "PARETO_FIGSIZE",
    "PHASE_COLOURS",
    "PHASE_MEANINGS",
    "SHIFT_FIGSIZE",
    "STYLE",
    "PlotError",
    "ShiftSignals",
    "cycle_overview",
    "operating_point_title",
    "overlay",
    "overlay_series",
    "pareto_figure",
    "save_figure",
    "save_image",
    "save_shift_figures",
    "shared_limits",
    "shift_diagram",
    "shift_figures",
]

DPI = 120
"""Resolution of saved PNG files [dots per inch]."""

SHIFT_FIGSIZE = (10.0, 13.0)
"""Size of a :func:`shift_diagram` [in]: 1200 x 1560 pixels at :data:`DPI`."""

OVERLAY_FIGSIZE = (10.0, 14.0)
"""Size of an :func:`overlay` [in]: 1200 x 1680 pixels at :data:`DPI`."""

CYCLE_FIGSIZE = (10.0, 6.0)
"""Size of a :func:`cycle_overview` [in]: 1200 x 720 pixels at :data:`DPI`."""

PARETO_FIGSIZE = (5.0, 4.2)
"""Size of one operating point's panel of a :func:`pareto_figure` [in] (the figure is a grid of them)."""

STYLE: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 7.5,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.linewidth": 0.5,
    "grid.alpha": 0.4,
    "axes.linewidth": 0.8,
    "axes.spines.top": False,
    "lines.linewidth": 1.3,
    "legend.framealpha": 0.85,
    "legend.edgecolor": "0.8",
    "svg.fonttype": "none",
    "svg.hashsalt": "bondshift",
}
"""Matplotlib rc parameters every figure of this module is drawn (and saved) with."""

# Okabe-Ito: distinguishable with the common colour-vision deficiencies
_BLACK, _ORANGE, _SKY, _GREEN, _YELLOW, _BLUE, _VERMILLION, _PURPLE = (
    "#000000", "#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7",
)  # fmt: skip

CONTROLLER_COLOURS = (_BLUE, _VERMILLION, _GREEN, _ORANGE, _PURPLE, _SKY, _BLACK, _YELLOW)
"""Colours of the controllers in an :func:`overlay`, in order (repeated beyond eight)."""

PHASE_COLOURS = ("#dce9f5", "#fbe8d3")
"""The two light colours that alternate over consecutive shift phases."""

PHASE_MEANINGS: dict[str, str] = {
    "PREP": "fill the oncoming clutch",
    "TORQUE": "torque handover",
    "SPEED": "speed change to the new gear",
    "REINST": "engine torque reinstated",
}
"""What each shift phase is, as the phase strip of an :func:`overlay` explains it."""

METRIC_LABELS: dict[str, str] = {
    "shift_time_s": "shift time [s]",
    "torque_phase_s": "torque phase [s]",
    "speed_phase_s": "speed phase [s]",
    "peak_jerk_mps3": "peak jerk [m/s³]",
    "rms_jerk_mps3": "RMS jerk [m/s³]",
    "vdv_mps175": "vibration dose value [m/s^1.75]",
    "clutch_energy_J": "clutch heat [J]",
    "peak_clutch_power_W": "peak clutch power [W]",
    "output_torque_dip_pct": "output torque dip [%]",
    "output_torque_dip_Nm": "output torque dip [N m]",
    "engine_speed_rpm": "engine speed [rpm]",
    "engine_torque": "engine torque [N m]",
    "grade": "grade [-]",
}
"""Words for the metric and scenario columns of a sweep (axis labels of :func:`pareto_figure`)."""

_CYCLE_SHIFT_COLOUR = "#d0d0d0"  # shifts in a drive cycle: one grey, visible at the cycle's time scale
_SYNC_COLOURS = ("0.45", "0.45")  # the synchronous speeds: grey, told apart by line style
_RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
_SPEED_UNITS = {"": _RAD_S_TO_RPM, "rad/s": _RAD_S_TO_RPM, "rad s^-1": _RAD_S_TO_RPM, "1/s": _RAD_S_TO_RPM,
                "rpm": 1.0, "1/min": 1.0, "rev/min": 1.0, "min^-1": 1.0}  # fmt: skip
_TORQUE_UNITS = {"": 1.0, "N*m": 1.0, "N m": 1.0, "Nm": 1.0, "N.m": 1.0, "N·m": 1.0, "kN*m": 1e3, "kN m": 1e3}
_ACCEL_UNITS = {"": 1.0, "m/s^2": 1.0, "m/s2": 1.0, "m/s²": 1.0, "m s^-2": 1.0, "m/s**2": 1.0}
_VELOCITY_UNITS = {"": 3.6, "m/s": 3.6, "m s^-1": 3.6, "km/h": 1.0, "kph": 1.0}
_PEDAL_UNITS = {"": 100.0, "1": 100.0, "-": 100.0, "%": 1.0}
_GEAR_UNITS = {"": 1.0, "1": 1.0, "-": 1.0}


class PlotError(ValueError):
    """A signal cannot be plotted as asked (unknown unit, nothing to plot)."""


# ---------------------------------------------------------------------------------------------
# signal roles
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ShiftSignals:
    """Which signal of the results plays which role in a shift diagram (None: not drawn).

    Parameters
    ----------
    input_speed : str or None
        Input-shaft (turbine) speed.
    output_speed : str or None
        Gearbox output-shaft speed; with the gear ratios in the results' metadata
        (``gear_ratios``: gear -> ratio, old gear first) the synchronous speeds of both gears are
        drawn as output speed times ratio.
    target_speed : str or None
        The controller's target profile of the oncoming slip.
    oncoming_slip, offgoing_slip : str or None
        Slip speeds of the oncoming and offgoing shift elements.
    oncoming_torque, offgoing_torque : str or None
        Torques the elements transmit.
    oncoming_capacity, offgoing_capacity : str or None
        The elements' torque capacities, as the actuators deliver them.
    oncoming_command, offgoing_command : str or None
        The capacities the controller commands (the actuators' input).
    engine_torque : str or None
        Engine (or input) torque.
    engine_full_load : str or None
        The engine's full-load torque at its current speed [N m] (the most it can give).
    output_torque : str or None
        Output-shaft torque.
    vehicle_acceleration : str or None
        Longitudinal vehicle acceleration [m/s²], drawn and differentiated and low-pass
        filtered into the jerk (:func:`simulator.metrics.jerk`).
    """

    input_speed: str | None = None
    output_speed: str | None = None
    target_speed: str | None = None
    oncoming_slip: str | None = None
    offgoing_slip: str | None = None
    oncoming_command: str | None = None
    oncoming_capacity: str | None = None
    oncoming_torque: str | None = None
    offgoing_command: str | None = None
    offgoing_capacity: str | None = None
    offgoing_torque: str | None = None
    engine_torque: str | None = None
    engine_full_load: str | None = None
    output_torque: str | None = None
    vehicle_acceleration: str | None = None

    @classmethod
    def for_elements(
        cls,
        oncoming: str,
        offgoing: str,
        *,
        input_speed: str | None = "w_turbine_rpm",
        output_speed: str | None = "w_output_rpm",
        target_speed: str | None = None,
        engine_torque: str | None = "tau_engine",
        engine_full_load: str | None = "tau_engine_full_load",
        output_torque: str | None = "tau_shaft",
        vehicle_acceleration: str | None = "a_vehicle",
        slip: str = "w_{}",
        torque: str = "tau_{}",
        capacity: str = "cap_{}",
        command: str | None = "cmd_{}",
    ) -> ShiftSignals:
        """The roles for a shift from element ``offgoing`` to element ``oncoming``.

        The defaults are the names of the tidy shift results of :mod:`bondshift.scenarios`
        (slip ``w_<el>``, transmitted torque ``tau_<el>``, capacity ``cap_<el>``, command
        ``cmd_<el>``); for the raw simulator output pass ``capacity="cap({})"``,
        ``command="cmd({})"`` and the raw shaft names.  Use :meth:`available` to drop the roles
        a record does not have.

        Parameters
        ----------
        oncoming, offgoing : str
            Element names, e.g. ``"Cl2"`` and ``"Br1"``.
        input_speed, output_speed, target_speed, engine_torque, engine_full_load, output_torque, \
vehicle_acceleration : str or None
            Signal names of these roles (None: not drawn).
        slip, torque, capacity : str
            ``str.format`` templates for an element's slip, transmitted torque and capacity.
        command : str or None
            ``str.format`` template of the controller's capacity command (None: not drawn).

        Returns
        -------
        ShiftSignals

        Examples
        --------
        >>> ShiftSignals.for_elements("Cl2", "Br1").oncoming_command
        'cmd_Cl2'
        >>> ShiftSignals.for_elements("Cl2", "Br1", capacity="cap({})").offgoing_capacity
        'cap(Br1)'
        """
        return cls(
            input_speed=input_speed,
            output_speed=output_speed,
            target_speed=target_speed,
            oncoming_slip=slip.format(oncoming),
            offgoing_slip=slip.format(offgoing),
            oncoming_command=command.format(oncoming) if command else None,
            oncoming_capacity=capacity.format(oncoming),
            oncoming_torque=torque.format(oncoming),
            offgoing_command=command.format(offgoing) if command else None,
            offgoing_capacity=capacity.format(offgoing),
            offgoing_torque=torque.format(offgoing),
            engine_torque=engine_torque,
            engine_full_load=engine_full_load,
            output_torque=output_torque,
            vehicle_acceleration=vehicle_acceleration,
        )

    def available(self, results: Results) -> ShiftSignals:
        """A copy with the roles whose signal is not in ``results`` set to None.

        Examples
        --------
        >>> from simulator.results import Results
        >>> r = Results([0.0, 1.0], {"w_turbine_rpm": [2000.0, 1900.0]})
        >>> ShiftSignals.for_elements("Cl2", "Br1").available(r).present(r)
        ['input_speed']
        """
        return replace(self, **{f.name: None for f in fields(self)
                                if getattr(self, f.name) is not None and getattr(self, f.name) not in results})

    def present(self, results: Results) -> list[str]:
        """The roles whose signal is set, in field order (each must exist in ``results``).

        Raises
        ------
        simulator.results.UnknownSignalError
            If a named signal is not in ``results``.
        """
        roles = []
        for f in fields(self):
            name = getattr(self, f.name)
            if name is not None:
                results[name]  # raises UnknownSignalError naming the signal
                roles.append(f.name)
        return roles


@dataclass(frozen=True)
class _Role:
    label: str
    colour: str
    linestyle: Any
    quantity: str
    linewidth: float = 1.3
    zorder: float = 3.0


_DOTTED = (0, (1, 1.5))
_DASHED = (0, (4, 2))
_DASHDOT = (0, (6, 2, 1, 2))

# role -> legend label, colour in a single diagram, line style, quantity
_ROLES: dict[str, _Role] = {
    "input_speed": _Role("input shaft", _BLACK, "-", "speed"),
    "output_speed": _Role("output shaft", _PURPLE, "-", "speed", 1.1),
    "target_speed": _Role("target (controller)", "0.2", (0, (5, 2)), "speed", 1.2, 4.0),  # above the slip it tracks
    "oncoming_slip": _Role("oncoming slip", _BLUE, "-", "speed"),
    "offgoing_slip": _Role("offgoing slip", _VERMILLION, "-", "speed"),
    "oncoming_command": _Role("oncoming: controller command", _BLUE, _DOTTED, "torque", 1.3, 3.5),
    "oncoming_capacity": _Role("oncoming: actuator capacity", _BLUE, _DASHED, "torque", 1.0),
    "oncoming_torque": _Role("oncoming: transmitted", _BLUE, "-", "torque", 1.6),
    "offgoing_command": _Role("offgoing: controller command", _VERMILLION, _DOTTED, "torque", 1.3, 3.5),
    "offgoing_capacity": _Role("offgoing: actuator capacity", _VERMILLION, _DASHED, "torque", 1.0),
    "offgoing_torque": _Role("offgoing: transmitted", _VERMILLION, "-", "torque", 1.6),
    "engine_torque": _Role("engine (after intervention)", _GREEN, "-", "torque"),
    "engine_full_load": _Role("engine full load", "0.35", _DASHDOT, "torque", 1.0),
    "output_torque": _Role("output shaft", _BLACK, "-", "torque"),
    "vehicle_acceleration": _Role("vehicle", _BLACK, "-", "acceleration"),
}

# the role line styles of an overlay (colour is the controller's); roles not listed are not overlaid
_OVERLAY_STYLES: dict[str, Any] = {
    "input_speed": "-",
    "target_speed": "-",  # a wide translucent band (_OVERLAY_BAND) the tracking slip runs inside
    "oncoming_slip": "-",
    "offgoing_slip": _DASHED,
    "oncoming_command": _DOTTED,
    "oncoming_torque": "-",
    "offgoing_command": _DASHDOT,
    "offgoing_torque": _DASHED,
    "engine_torque": "-",
    "output_torque": "-",
    "vehicle_acceleration": "-",
    "jerk": "-",
}
_OVERLAY_LABELS = {"oncoming_command": "oncoming: command", "offgoing_command": "offgoing: command"}

# roles drawn once, from the first controller, in grey: the same for every controller up to small differences
_OVERLAY_REFERENCE = ("engine_full_load",)

# roles drawn as a wide translucent band under the lines (a target the other lines follow): (width, alpha)
_OVERLAY_BAND: dict[str, tuple[float, float]] = {"target_speed": (6.0, 0.3)}


def _overlay_width(index: int, count: int) -> float:
    """Line width of the ``index``-th of ``count`` controllers: the first widest, the last 1.0."""
    if count <= 1:
        return 1.3
    return 1.0 + 1.1 * (count - 1 - index)


def _overlay_line(role: str, index: int = 0, count: int = 1) -> dict[str, Any]:
    """Line style, width, transparency and z-order of ``role`` of the ``index``-th controller in an overlay."""
    if role in _OVERLAY_BAND:
        width, alpha = _OVERLAY_BAND[role]
        return {"linestyle": _OVERLAY_STYLES[role], "linewidth": width, "alpha": alpha, "zorder": 2.5,
                "solid_capstyle": "butt"}
    return {"linestyle": _OVERLAY_STYLES[role], "linewidth": _overlay_width(index, count), "zorder": 3.0 + 0.1 * index,
            "alpha": 0.85 if index < count - 1 else 1.0}


@dataclass(frozen=True)
class _Panel:
    key: str
    ylabel: str
    roles: tuple[str, ...]
    height: float


_PANELS: tuple[_Panel, ...] = (
    _Panel("speed", "speed [rpm]", ("input_speed", "output_speed"), 1.3),
    _Panel("slip", "slip speed [rpm]", ("target_speed", "oncoming_slip", "offgoing_slip"), 1.0),
    _Panel("clutch", "clutch torque [N m]", ("oncoming_command", "oncoming_capacity", "oncoming_torque",
                                              "offgoing_command", "offgoing_capacity", "offgoing_torque"), 1.3),
    _Panel("engine", "engine torque [N m]", ("engine_torque", "engine_full_load"), 0.9),
    _Panel("output", "output torque [N m]", ("output_torque",), 0.9),
    _Panel("acceleration", "vehicle accel. [m/s²]", ("vehicle_acceleration",), 0.9),
    _Panel("jerk", "jerk [m/s³]", (), 0.9),
)
_SHARED_PANELS = ("output", "acceleration", "jerk")
_QUANTITY_UNITS = {"speed": (_SPEED_UNITS, "rpm"), "torque": (_TORQUE_UNITS, "N m"),
                   "acceleration": (_ACCEL_UNITS, "m/s²")}


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


@contextmanager
def _style() -> Iterator[None]:
    with matplotlib.rc_context(STYLE):
        yield


def _converted(results: Results, name: str, table: Mapping[str, float], target: str) -> np.ndarray:
    """Signal ``name`` converted to ``target`` units, or a PlotError naming the unit."""
    unit = results.unit(name).strip()
    if unit not in table:
        known = ", ".join(repr(u) for u in table if u)
        raise PlotError(f"signal {name!r} has unit {unit!r}, which cannot be shown in {target} (known: {known})")
    return np.asarray(results[name], dtype=float) * table[unit]


def _role_values(results: Results, signals: ShiftSignals, role: str) -> np.ndarray:
    table, target = _QUANTITY_UNITS[_ROLES[role].quantity]
    return _converted(results, getattr(signals, role), table, target)


def _jerk(results: Results, signals: ShiftSignals, cutoff_hz: float) -> tuple[np.ndarray, np.ndarray] | str | None:
    """``(t, jerk)``, a reason why it could not be computed, or None without an acceleration."""
    if signals.vehicle_acceleration is None:
        return None
    acc = _converted(results, signals.vehicle_acceleration, _ACCEL_UNITS, "m/s²")
    from simulator.metrics import MetricsError, jerk  # deferred: simulator imports the CasADi tool chain

    try:
        return jerk(results.time, acc, cutoff_hz=cutoff_hz)
    except MetricsError as exc:
        return str(exc)


def _gear_ratios(results: Results) -> list[tuple[str, float]]:
    """``metadata["gear_ratios"]`` as ``[(gear, ratio), ...]``, old gear first (empty if absent)."""
    ratios = results.metadata.get("gear_ratios")
    if not isinstance(ratios, Mapping):
        return []
    out = []
    for gear, ratio in ratios.items():
        try:
            out.append((str(gear), float(ratio)))
        except (TypeError, ValueError):
            continue
    return out[:2]


def _sync_speeds(results: Results, signals: ShiftSignals) -> list[tuple[str, np.ndarray, Any]]:
    """``(label, speed [rpm], line style)`` of the synchronous input speed of the old and new gear."""
    if signals.output_speed is None:
        return []
    w_out = _converted(results, signals.output_speed, _SPEED_UNITS, "rpm")
    styles = ((0, (3, 1.5)), (0, (8, 2)))
    return [(f"synchronous, gear {gear} (output × {ratio:.3g})", w_out * ratio, styles[i])
            for i, (gear, ratio) in enumerate(_gear_ratios(results))]


def _meta_name(results: Results, key: str) -> str | None:
    """``metadata[key]`` as a name: the string itself, or the ``name``/``kind`` of a mapping."""
    value = results.metadata.get(key)
    if isinstance(value, Mapping):
        value = value.get("name") or value.get("kind")
    return value if isinstance(value, str) and value else None


def operating_point_title(results: Results) -> str:
    """The shift and its operating point in words, from ``results.metadata``.

    E.g. ``"3->4 power-on upshift, 250 N m at 2500 rpm, 55 km/h"``: the ``scenario`` name, the
    shift type from the sign of ``operating_point["engine_torque"]`` (power-on above zero) and the
    ``gear_ratios`` (an upshift lowers the ratio), the engine torque and speed and the vehicle
    speed; the parts that are not recorded are left out (``"shift"`` when nothing is).

    Parameters
    ----------
    results : Results

    Returns
    -------
    str
    """
    name = _meta_name(results, "scenario") or "shift"
    op = results.metadata.get("operating_point")
    op = op if isinstance(op, Mapping) else {}
    kind = []
    torque = op.get("engine_torque")
    if isinstance(torque, int | float):
        kind.append("power-on" if torque > 0 else "power-off")
    ratios = _gear_ratios(results)
    if len(ratios) == 2 and ratios[0][1] != ratios[1][1]:
        kind.append("upshift" if ratios[1][1] < ratios[0][1] else "downshift")
    head = " ".join([name, *kind])
    parts = []
    speed = op.get("engine_speed_rpm")
    if isinstance(torque, int | float) and isinstance(speed, int | float):
        parts.append(f"{torque:.0f} N m at {speed:.0f} rpm")
    v = op.get("vehicle_speed_kmh")
    if isinstance(v, int | float):
        parts.append(f"{v:.0f} km/h")
    grade = op.get("grade")
    if isinstance(grade, int | float) and grade:
        parts.append(f"grade {100 * grade:.0f} %")
    return ", ".join([head, *parts])


def _default_title(results: Results, fallback: str = "shift") -> str:
    controller = _meta_name(results, "controller")
    if _meta_name(results, "scenario") is None and controller is None:
        return fallback
    head = operating_point_title(results) if _meta_name(results, "scenario") else None
    return " - ".join(p for p in (head, controller) if p)


def _xlim(ax: Axes, results: Sequence[Results], window: tuple[float, float] | None) -> None:
    if window is not None:
        ax.set_xlim(float(window[0]), float(window[1]))
        return
    spans = [(r.time[0], r.time[-1]) for r in results if len(r)]
    if spans:
        lo, hi = min(s[0] for s in spans), max(s[1] for s in spans)
        if hi > lo:
            ax.set_xlim(lo, hi)


def _shade_phases(
    axes: Sequence[Axes], results: Results, *, label: bool, colours: Sequence[str] = PHASE_COLOURS
) -> None:
    """Shade the phases on every axis (alternating ``colours``); label them above the first axis."""
    top = axes[0]
    trans = blended_transform_factory(top.transData, top.transAxes)
    for i, phase in enumerate(results.phases):
        colour = colours[i % len(colours)]
        for ax in axes:
            ax.axvspan(phase.start, phase.end, facecolor=colour, edgecolor="none", alpha=0.9, zorder=0)
        if label:
            text = top.text(
                0.5 * (phase.start + phase.end),
                1.01,
                phase.name,
                transform=trans,
                ha="center",
                va="bottom",
                fontsize=8,
                fontweight="bold",
                color="0.25",
                clip_on=False,
            )
            text.set_gid(f"phase-label-{phase.name}")


def _mark_switches(axes: Sequence[Axes], results: Results) -> None:
    """A thin vertical line per mode switch on every axis, named at the bottom of the first axis."""
    top = axes[0]
    trans = blended_transform_factory(top.transData, top.transAxes)
    for s in results.mode_switches:
        for ax in axes:
            ax.axvline(s.time, color="0.35", linewidth=0.6, linestyle=(0, (2, 2)), zorder=1)
        text = top.text(
            s.time,
            0.03,
            f" {s.element} {s.new}",
            transform=trans,
            rotation=90,
            ha="right",
            va="bottom",
            fontsize=6.5,
            color="0.3",
            bbox={"boxstyle": "square,pad=0.1", "facecolor": "white", "edgecolor": "none", "alpha": 0.7},
        )
        text.set_gid(f"mode-switch-{s.element}")


def _no_data(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"{what}: not recorded", transform=ax.transAxes, ha="center", va="center", color="0.5")


def _legend(ax: Axes, handles: Sequence[Any] | None = None, **kwargs: Any) -> None:
    """The legend of ``ax`` to its right, outside the data (constrained layout makes room)."""
    handles = list(handles) if handles is not None else ax.get_legend_handles_labels()[0]
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, ncols=1,
                  **kwargs)


def _window_mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= window[0]) & (t <= window[1])


def _padded(lo: float, hi: float, symmetric: bool = False) -> tuple[float, float]:
    if symmetric:
        m = max(abs(lo), abs(hi)) or 1.0
        return -1.08 * m, 1.08 * m
    span = hi - lo or max(abs(hi), 1.0)
    return lo - 0.06 * span, hi + 0.06 * span


def shared_limits(
    results_by_controller: Mapping[str, Results],
    signals: ShiftSignals | Mapping[str, ShiftSignals],
    *,
    window: tuple[float, float] | None = None,
    jerk_cutoff_hz: float = 10.0,
) -> dict[str, tuple[float, float]]:
    """One y range for the output torque, acceleration and jerk panels of several controllers' figures.

    The figures of one comparison then share these scales (:func:`save_shift_figures` passes
    them to every :func:`shift_diagram` and the :func:`overlay`), so a jerk that looks twice as
    large is twice as large.  The jerk range is symmetric about zero.

    Parameters
    ----------
    results_by_controller : mapping of str to Results
    signals : ShiftSignals or mapping of str to ShiftSignals
    window : (float, float), optional
        Time range the figures show [s] (the data outside it does not widen the range).
    jerk_cutoff_hz : float
        Low-pass cut-off of the jerk.

    Returns
    -------
    dict of str to tuple of float
        Panel key (``"output"``, ``"acceleration"``, ``"jerk"``) -> (low, high); a panel without
        data in any run is left out.
    """
    values: dict[str, list[np.ndarray]] = {k: [] for k in _SHARED_PANELS}
    for name, res in results_by_controller.items():
        sig = signals if isinstance(signals, ShiftSignals) else signals[name]
        mask = _window_mask(res.time, window)
        if sig.output_torque is not None and sig.output_torque in res:
            values["output"].append(_role_values(res, sig, "output_torque")[mask])
        if sig.vehicle_acceleration is not None and sig.vehicle_acceleration in res:
            values["acceleration"].append(_role_values(res, sig, "vehicle_acceleration")[mask])
            j = _jerk(res, sig, jerk_cutoff_hz)
            if isinstance(j, tuple):
                values["jerk"].append(j[1][_window_mask(j[0], window)])
    out = {}
    for key, arrays in values.items():
        data = np.concatenate(arrays) if arrays else np.array([])
        data = data[np.isfinite(data)]
        if data.size:
            out[key] = _padded(float(data.min()), float(data.max()), symmetric=key == "jerk")
    return out


def _panel_axes(fig: Figure, count: int, heights: Sequence[float]) -> list[Axes]:
    axes = fig.subplots(count, 1, sharex=True, gridspec_kw={"height_ratios": list(heights)})
    return list(np.atleast_1d(axes))


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------


def shift_diagram(
    results: Results,
    *,
    signals: ShiftSignals,
    title: str | None = None,
    window: tuple[float, float] | None = None,
    jerk_cutoff_hz: float = 10.0,
    limits: Mapping[str, tuple[float, float]] | None = None,
    figsize: tuple[float, float] = SHIFT_FIGSIZE,
) -> Figure:
    """One controller's shift in seven stacked panels sharing the time axis.

    Panels, top to bottom (each axis has the gid ``"panel-<key>"``): ``speed`` -- input shaft,
    output shaft and the synchronous speeds of the old and new gear [rpm]; ``slip`` -- oncoming
    and offgoing slip and the controller's target [rpm]; ``clutch`` -- per element (oncoming
    blue, offgoing vermillion) the controller's command (dotted), the actuator's capacity
    (dashed) and the transmitted torque (solid) [N m]; ``engine`` -- engine torque and its
    full-load line [N m]; ``output`` -- output torque [N m]; ``acceleration`` -- vehicle
    acceleration [m/s²]; ``jerk`` -- its filtered derivative [m/s³].  Phases are shaded and
    labelled above the top panel, mode switches drawn as thin dashed lines named after their
    element; each legend sits right of its panel.

    Parameters
    ----------
    results : Results
        One simulation run.
    signals : ShiftSignals
        The signal of each role; roles set to None are left out (a panel without any signal
        says "not recorded").
    title : str, optional
        Figure title; default the operating point (:func:`operating_point_title`) and the
        controller, from ``results.metadata``.
    window : (float, float), optional
        Time range shown [s]; default the whole record.
    jerk_cutoff_hz : float
        Low-pass cut-off of the jerk (see :func:`simulator.metrics.jerk`).
    limits : mapping of str to tuple of float, optional
        Fixed y ranges by panel key (e.g. from :func:`shared_limits`); other panels scale to
        their data.
    figsize : (float, float)
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    simulator.results.UnknownSignalError
        A named signal is not in the results.
    PlotError
        A signal's unit cannot be converted to the panel's unit.
    """
    roles = signals.present(results)
    t = results.time
    with _style():
        fig = Figure(figsize=figsize, layout="constrained")
        axes = _panel_axes(fig, len(_PANELS), [p.height for p in _PANELS])
        for ax, panel in zip(axes, _PANELS, strict=True):
            ax.set_ylabel(panel.ylabel)
            ax.set_gid(f"panel-{panel.key}")
            handles = []
            if panel.key == "speed":
                for label, values, style in _sync_speeds(results, signals):
                    (line,) = ax.plot(t, values, color=_SYNC_COLOURS[0], linestyle=style, linewidth=1.0,
                                      label=label, zorder=2.5)
                    line.set_gid("line-sync-" + label.split("gear ")[1].split(" ")[0])
                    handles.append(line)
            for role in (r for r in panel.roles if r in roles):
                spec = _ROLES[role]
                (line,) = ax.plot(
                    t,
                    _role_values(results, signals, role),
                    color=spec.colour,
                    linestyle=spec.linestyle,
                    linewidth=spec.linewidth,
                    label=f"{spec.label} ({getattr(signals, role)})",
                    zorder=spec.zorder,
                )
                line.set_gid(f"line-{role}")
                handles.append(line)
            if panel.key == "jerk":
                j = _jerk(results, signals, jerk_cutoff_hz)
                if isinstance(j, tuple):
                    (line,) = ax.plot(j[0], j[1], color=_PURPLE, linewidth=1.2,
                                      label=f"vehicle jerk ({jerk_cutoff_hz:g} Hz low-pass)", zorder=3)
                    line.set_gid("line-jerk")
                    handles.append(line)
                    ax.axhline(0.0, color="0.5", linewidth=0.6, zorder=1)
                elif isinstance(j, str):
                    handles.append(Line2D([], [], color="none", label="jerk: n/a (record too short or too coarse)"))
            if handles:
                _legend(ax, handles)
            else:
                _no_data(ax, panel.ylabel.split(" [")[0])
            if limits and panel.key in limits:
                ax.set_ylim(*limits[panel.key])
        axes[-1].set_xlabel("time [s]")
        _shade_phases(axes, results, label=True)
        _mark_switches(axes, results)
        _xlim(axes[-1], [results], window)
        fig.suptitle(title if title is not None else _default_title(results))
    return fig


def overlay_series(
    results_by_controller: Mapping[str, Results],
    signals: ShiftSignals | Mapping[str, ShiftSignals],
    *,
    jerk_cutoff_hz: float = 10.0,
) -> list[str]:
    """The series an :func:`overlay` of these runs draws, as ``"<controller>/<role>"`` (its lines' gids).

    Reference lines drawn once (the synchronous speeds, the full-load line) are
    ``"reference/<role>"``.  Computed from the runs without drawing, so that a stored list
    (the README image's) can be checked against fresh results cheaply.

    Parameters
    ----------
    results_by_controller : mapping of str to Results
    signals : ShiftSignals or mapping of str to ShiftSignals
    jerk_cutoff_hz : float

    Returns
    -------
    list of str
    """
    names = list(results_by_controller)
    out: list[str] = []
    first = results_by_controller[names[0]] if names else None
    for name in names:
        res = results_by_controller[name]
        sig = signals if isinstance(signals, ShiftSignals) else signals[name]
        roles = sig.present(res)
        for panel in _PANELS:
            if panel.key == "speed" and name == names[0]:
                out.extend(f"reference/sync-{g}" for g, _ in (_gear_ratios(res) if sig.output_speed else []))
            for role in panel.roles:
                if role not in roles:
                    continue
                if role in _OVERLAY_REFERENCE:
                    if res is first:
                        out.append(f"reference/{role}")
                elif role in _OVERLAY_STYLES:
                    out.append(f"{name}/{role}")
            if panel.key == "jerk" and isinstance(_jerk(res, sig, jerk_cutoff_hz), tuple):
                out.append(f"{name}/jerk")
    return out


def overlay(
    results_by_controller: Mapping[str, Results],
    signals: ShiftSignals | Mapping[str, ShiftSignals],
    *,
    title: str | None = None,
    window: tuple[float, float] | None = None,
    jerk_cutoff_hz: float = 10.0,
    limits: Mapping[str, tuple[float, float]] | None = None,
    figsize: tuple[float, float] = OVERLAY_FIGSIZE,
) -> Figure:
    """Several controllers' shifts overlaid: the panels of :func:`shift_diagram`, one colour each.

    Per controller the overlay draws the input shaft speed, the slips (and the target as a wide
    translucent band the tracking slip runs in), the transmitted clutch torques and the commands,
    the engine and output torques, the vehicle acceleration and the jerk; the actuator capacities
    are left to the single diagrams.  The synchronous speeds and the full-load line are drawn once,
    in grey, from the first controller.  The first controller's lines are the widest and the
    last's the thinnest, later ones on top: where two controllers' curves coincide, both stay
    visible.  A strip on top shows each controller's phases (one row each, labelled, with a
    legend saying what the phases and the ticks are); the figure legend at the bottom maps colours
    to controllers.  Each drawn line has the gid ``"<controller>/<role>"`` (``role`` a
    :class:`ShiftSignals` field or ``"jerk"``; see :func:`overlay_series`).

    Parameters
    ----------
    results_by_controller : mapping of str to Results
        Controller name -> its run, in display order.
    signals : ShiftSignals or mapping of str to ShiftSignals
        One set of roles for all controllers, or one per controller.
    title : str, optional
        Default: ``"<operating point>: controllers compared"`` from the first run's metadata.
    window : (float, float), optional
        Time range shown [s]; default the union of the records.
    jerk_cutoff_hz : float
        Low-pass cut-off of the jerk.
    limits : mapping of str to tuple of float, optional
        Fixed y ranges by panel key (see :func:`shift_diagram`).
    figsize : (float, float)
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    PlotError
        If ``results_by_controller`` is empty or a unit cannot be converted.
    simulator.results.UnknownSignalError
        A named signal is not in a run.
    """
    if not results_by_controller:
        raise PlotError("overlay needs at least one controller's results")
    names = list(results_by_controller)

    def signals_of(name: str) -> ShiftSignals:
        if isinstance(signals, ShiftSignals):
            return signals
        try:
            return signals[name]
        except KeyError:
            raise PlotError(f"no ShiftSignals for controller {name!r}") from None

    colours = {name: CONTROLLER_COLOURS[i % len(CONTROLLER_COLOURS)] for i, name in enumerate(names)}
    count = len(names)
    with _style():
        fig = Figure(figsize=figsize, layout="constrained")
        axes = _panel_axes(fig, 1 + len(_PANELS), [0.3 + 0.16 * count, *(p.height for p in _PANELS)])
        strip, panels = axes[0], axes[1:]
        keys: dict[str, list[Line2D]] = {p.key: [] for p in _PANELS}
        used: dict[str, list[str]] = {p.key: [] for p in _PANELS}
        for index, name in enumerate(names):
            res, sig = results_by_controller[name], signals_of(name)
            roles = sig.present(res)
            for ax, panel in zip(panels, _PANELS, strict=True):
                if panel.key == "speed" and index == 0:
                    for label, values, style in _sync_speeds(res, sig):
                        gear = label.split("gear ")[1].split(" ")[0]
                        (line,) = ax.plot(res.time, values, color=_SYNC_COLOURS[0], linestyle=style, linewidth=1.0,
                                          label=label.split(" (")[0], zorder=2.4)
                        line.set_gid(f"reference/sync-{gear}")
                        keys[panel.key].append(line)
                for role in panel.roles:
                    if role not in roles:
                        continue
                    if role in _OVERLAY_REFERENCE:
                        if index == 0:
                            spec = _ROLES[role]
                            (line,) = ax.plot(res.time, _role_values(res, sig, role), color=spec.colour,
                                              linestyle=spec.linestyle, linewidth=1.0, label=spec.label, zorder=2.4)
                            line.set_gid(f"reference/{role}")
                            keys[panel.key].append(line)
                        continue
                    if role not in _OVERLAY_STYLES:
                        continue
                    (line,) = ax.plot(res.time, _role_values(res, sig, role), color=colours[name],
                                      label=f"{name}: {_ROLES[role].label}", **_overlay_line(role, index, count))
                    line.set_gid(f"{name}/{role}")
                    if role not in used[panel.key]:
                        used[panel.key].append(role)
                if panel.key == "jerk":
                    j = _jerk(res, sig, jerk_cutoff_hz)
                    if isinstance(j, tuple):
                        (line,) = ax.plot(j[0], j[1], color=colours[name], label=f"{name}: jerk",
                                          **_overlay_line("jerk", index, count))
                        line.set_gid(f"{name}/jerk")
                        if "jerk" not in used[panel.key]:
                            used[panel.key].append("jerk")
        for ax, panel in zip(panels, _PANELS, strict=True):
            ax.set_ylabel(panel.ylabel)
            ax.set_gid(f"panel-{panel.key}")
            handles: list[Any] = list(keys[panel.key])
            if len(used[panel.key]) > 1 or panel.key in ("clutch", "slip"):  # line styles tell the roles apart
                for role in used[panel.key]:
                    style = _overlay_line(role, count - 1, count)
                    if role in _OVERLAY_BAND:
                        style["alpha"] = 0.5
                    label = "jerk" if role == "jerk" else _OVERLAY_LABELS.get(role, _ROLES[role].label)
                    handles.append(Line2D([], [], color="0.2", label=label, **style))
            if panel.key == "jerk" and used[panel.key]:
                ax.axhline(0.0, color="0.5", linewidth=0.6, zorder=1)
                handles.append(Line2D([], [], color="0.2", label=f"vehicle jerk ({jerk_cutoff_hz:g} Hz low-pass)"))
            if handles:
                _legend(ax, handles)
            elif not used[panel.key]:
                _no_data(ax, panel.ylabel.split(" [")[0])
            if limits and panel.key in limits:
                ax.set_ylim(*limits[panel.key])
        panels[-1].set_xlabel("time [s]")
        _phase_strip(strip, results_by_controller, colours)
        _xlim(panels[-1], list(results_by_controller.values()), window)
        fig.legend(
            handles=[Patch(facecolor=colours[n], edgecolor="none", label=n) for n in names],
            loc="outside lower center",
            ncols=min(len(names), 6),
            frameon=False,
            fontsize=8.5,
            title="controllers (the first drawn widest, so that coinciding curves stay visible)",
            title_fontsize=7.5,
        )
        first = results_by_controller[names[0]]
        fig.suptitle(title if title is not None else f"{operating_point_title(first)}: controllers compared")
    return fig


def _phase_strip(ax: Axes, results_by_controller: Mapping[str, Results], colours: Mapping[str, str]) -> None:
    """One row per controller: its phases as labelled bars, its mode switches as ticks; a legend says what they are."""
    names = list(results_by_controller)
    ax.grid(False)
    ax.set_ylim(len(names) - 0.5, -0.5)
    ax.set_yticks(range(len(names)), names)
    for tick, name in zip(ax.get_yticklabels(), names, strict=True):
        tick.set_color(colours[name])
        tick.set_fontweight("bold")
    ax.tick_params(axis="y", length=0)
    for spine in ("left", "right", "top"):
        ax.spines[spine].set_visible(False)
    seen: list[str] = []
    for row, name in enumerate(names):
        res = results_by_controller[name]
        for i, p in enumerate(res.phases):
            ax.broken_barh(
                [(p.start, p.duration)], (row - 0.38, 0.76), facecolors=PHASE_COLOURS[i % 2], edgecolors="0.6",
                linewidth=0.5,
            )  # fmt: skip
            text = ax.text(
                0.5 * (p.start + p.end), row, p.name, ha="center", va="center", fontsize=6.5, color="0.2", clip_on=True
            )
            text.set_gid(f"phase-label-{name}-{p.name}")
            if p.name not in seen:
                seen.append(p.name)
        if res.mode_switches:
            ax.plot(
                [s.time for s in res.mode_switches], [row] * len(res.mode_switches), linestyle="none", marker="|",
                markersize=9, markeredgewidth=1.5, color=colours[name],
            )  # fmt: skip
    handles = [Line2D([], [], color="none", label=f"{p}: {PHASE_MEANINGS[p]}" if p in PHASE_MEANINGS else p)
               for p in seen]
    handles.append(Line2D([], [], color="0.2", linestyle="none", marker="|", markersize=9, markeredgewidth=1.5,
                          label="a clutch locks or breaks loose"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=6.5,
              title="shift phases", title_fontsize=7.0, handlelength=0.8, handletextpad=0.4)
    ax.set_xlabel("")


def cycle_overview(
    results: Results,
    pedal: str | None = "pedal",
    gear: str | None = "gear",
    vehicle_speed: str | None = "v_kmh",
    *,
    title: str | None = None,
    window: tuple[float, float] | None = None,
    shade_phases: bool = True,
    figsize: tuple[float, float] = CYCLE_FIGSIZE,
) -> Figure:
    """A drive cycle at a glance: pedal [%], engaged gear and vehicle speed [km/h], stacked.

    Parameters
    ----------
    results : Results
        The drive-cycle run.
    pedal, gear, vehicle_speed : str or None
        Signal names (None: panel left out).  The pedal is a fraction (unit ``""``) or in ``%``;
        the gear is drawn as a step signal with integer ticks.
    title : str, optional
        Default ``"<scenario>: drive cycle"``.
    window : (float, float), optional
        Time range shown [s].
    shade_phases : bool
        Shade the shift phases in grey (unlabelled; a cycle has many shifts).
    figsize : (float, float)
        Figure size [in].

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    PlotError
        If every panel is left out or a unit cannot be converted.
    simulator.results.UnknownSignalError
        A named signal is not in the results.
    """
    panels = [(k, n) for k, n in (("pedal", pedal), ("gear", gear), ("speed", vehicle_speed)) if n is not None]
    if not panels:
        raise PlotError("cycle_overview needs at least one of pedal, gear and vehicle_speed")
    for _, name in panels:
        results[name]
    t = results.time
    with _style():
        fig = Figure(figsize=figsize, layout="constrained")
        axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
        for ax, (kind, name) in zip(axes, panels, strict=True):
            if kind == "pedal":
                (line,) = ax.plot(t, _converted(results, name, _PEDAL_UNITS, "%"), color=_GREEN, label=name)
                ax.set_ylabel("pedal [%]")
                ax.set_ylim(-5, 105)
            elif kind == "gear":
                (line,) = ax.plot(
                    t, _converted(results, name, _GEAR_UNITS, "gear"), color=_BLACK, drawstyle="steps-post", label=name
                )
                ax.set_ylabel("gear")
                ax.yaxis.set_major_locator(MaxNLocator(integer=True))
            else:
                (line,) = ax.plot(t, _converted(results, name, _VELOCITY_UNITS, "km/h"), color=_BLUE, label=name)
                ax.set_ylabel("vehicle speed [km/h]")
            line.set_gid(f"line-{kind}")
        axes[-1].set_xlabel("time [s]")
        if shade_phases:
            _shade_phases(list(axes), results, label=False, colours=(_CYCLE_SHIFT_COLOUR,))
        _xlim(axes[-1], [results], window)
        scenario = _meta_name(results, "scenario")
        fig.suptitle(title if title is not None else f"{scenario}: drive cycle" if scenario else "drive cycle")
    return fig


_OPERATING_COLUMNS = ("from_gear", "to_gear", "engine_speed_rpm", "engine_torque", "grade", "friction")


def _metric_label(column: str) -> str:
    return METRIC_LABELS.get(column, column.replace("_", " "))


def _operating_label(key: Mapping[str, Any]) -> str:
    parts = []
    if "from_gear" in key and "to_gear" in key:
        parts.append(f"{key['from_gear']}->{key['to_gear']}")
    if "engine_torque" in key:
        torque = float(key["engine_torque"])
        parts.append(f"{'power-on' if torque > 0 else 'power-off'} {torque:.0f} N m")
    if "engine_speed_rpm" in key:
        parts.append(f"at {float(key['engine_speed_rpm']):.0f} rpm")
    if "grade" in key and float(key["grade"] or 0.0):
        parts.append(f"grade {100 * float(key['grade']):.0f} %")
    if "friction" in key:
        parts.append(str(key["friction"]))
    return " ".join(parts) or "all runs"


def pareto_figure(
    df: Any,
    objectives: Sequence[str],
    *,
    operating_columns: Sequence[str] = _OPERATING_COLUMNS,
    max_panels: int = 12,
) -> Figure:
    """A sweep's trade-off, one panel per operating point: the first two objectives, coloured by the third.

    A Pareto front is a property of one operating point (a 2000 rpm shift is not traded
    against a 4000 rpm one), so the runs are grouped by the ``operating_columns`` that vary and
    each group's front (:func:`bondshift.sweep.pareto_front`) is ringed in its own panel.  Axis
    labels are words with units (:data:`METRIC_LABELS`), the panel titles the operating points.

    Parameters
    ----------
    df : pandas.DataFrame
        Successful runs (one row each) with the objective columns.
    objectives : sequence of str
        Two or three objective columns (all minimised).
    operating_columns : sequence of str
        Columns that define an operating point (those present that take more than one value).
    max_panels : int
        Most operating points drawn (the first ones in sorted order); the title says when more exist.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    PlotError
        For other than two or three objectives or no runs.
    """
    from .sweep import pareto_front  # deferred: the sweep module is not needed to draw a shift

    objectives = list(objectives)
    if len(objectives) not in (2, 3):
        raise PlotError(f"a Pareto plot takes 2 or 3 objectives, found {objectives}")
    d = df.dropna(subset=objectives)
    if len(d) == 0:
        raise PlotError("no run with all of " + ", ".join(objectives) + " to plot")
    varying = [c for c in operating_columns if c in d.columns and d[c].nunique(dropna=False) > 1]
    groups = list(d.groupby(varying, sort=True, dropna=False)) if varying else [((), d)]
    shown = groups[:max_panels]
    ncols = min(3, len(shown))
    nrows = math.ceil(len(shown) / ncols)
    x, y = objectives[0], objectives[1]
    with _style():
        fig = Figure(figsize=(PARETO_FIGSIZE[0] * ncols + (1.0 if len(objectives) == 3 else 0.0),
                              PARETO_FIGSIZE[1] * nrows), layout="constrained")
        axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
        norm = None
        if len(objectives) == 3:
            c = d[objectives[2]].to_numpy(float)
            norm = matplotlib.colors.Normalize(float(np.min(c)), float(np.max(c)))
        scatter = None
        for ax, (_, g) in zip(axes, shown, strict=False):
            front = pareto_front(g, objectives)
            if norm is not None:
                scatter = ax.scatter(g[x], g[y], c=g[objectives[2]], cmap="viridis", norm=norm, s=18, alpha=0.85)
            else:
                ax.scatter(g[x], g[y], s=18, color="0.55", label="setting")
            ax.scatter(front[x], front[y], s=70, facecolors="none", edgecolors=_VERMILLION, linewidths=1.5,
                       label=f"Pareto front ({len(front)} of {len(g)})")
            if len(objectives) == 2:
                f2 = front.sort_values(x)
                ax.plot(f2[x], f2[y], color=_VERMILLION, lw=0.8, alpha=0.6)
            ax.set_xlabel(_metric_label(x))
            ax.set_ylabel(_metric_label(y))
            point = {c: g[c].iloc[0] for c in operating_columns if c in g.columns}
            ax.set_title(_operating_label(point), fontsize=9)
            ax.legend(loc="upper right", fontsize=7)
        for ax in axes[len(shown):]:
            ax.set_visible(False)
        if scatter is not None:
            fig.colorbar(scatter, ax=list(axes[: len(shown)]), label=_metric_label(objectives[2]))
        more = f" (first {len(shown)} of {len(groups)} operating points)" if len(groups) > len(shown) else ""
        fig.suptitle(f"sweep: {_metric_label(x)} against {_metric_label(y)}, each operating point's front{more}")
    return fig


# ---------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------


def save_figure(fig: Figure, stem_path: str | PathLike[str], *, dpi: int = DPI,
                formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Write ``<stem>.png`` (``dpi``) and ``<stem>.svg``; return both paths, PNG first.

    A suffix ``.png``, ``.svg`` or ``.pdf`` on ``stem_path`` is dropped (``shift.png`` ->
    ``shift.png`` and ``shift.svg``); other dots are kept (``shift_3.4`` -> ``shift_3.4.png``).
    The directory is created if needed.  The PNG is ``figsize * dpi`` pixels (no tight
    cropping); the SVG keeps text as ``<text>`` elements and carries no date, so it is
    reproducible and searchable.  Each file is written atomically
    (:func:`codegen.files.atomic_output`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    stem_path : path-like
        Output path without suffix.
    dpi : int
        PNG resolution.
    formats : sequence of str
        The files to write, of ``"png"`` and ``"svg"`` (e.g. one each in two processes,
        :mod:`bondshift.figure_process`).  An SVG written without the PNG is the same file as
        one written after it: the layout is first run at the PNG's ``dpi``, as the PNG's
        drawing would leave it.

    Returns
    -------
    list of pathlib.Path
        ``[png, svg]`` (those of ``formats``).
    """
    unknown = sorted(set(formats) - {"png", "svg"})
    if unknown:
        raise ValueError(f"save_figure writes png and svg, not {', '.join(unknown)}")
    stem = Path(stem_path)
    if stem.suffix.lower() in (".png", ".svg", ".pdf"):
        stem = stem.with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    png, svg = Path(f"{stem}.png"), Path(f"{stem}.svg")
    from .files import atomic_output  # a killed run leaves the old figure or the new one, never 0 bytes

    with _style():
        if "png" in formats:
            with atomic_output(png) as tmp:
                fig.savefig(tmp, format="png", dpi=dpi)
        elif fig.get_layout_engine() is not None:  # the layout state the PNG's drawing leaves
            screen_dpi = fig.dpi
            fig.dpi = dpi
            try:
                fig.get_layout_engine().execute(fig)
            finally:
                fig.dpi = screen_dpi
        if "svg" in formats:
            with atomic_output(svg) as tmp:
                fig.savefig(tmp, format="svg", metadata={"Date": None})
    return [p for p, f in ((png, "png"), (svg, "svg")) if f in formats]


def save_image(fig: Figure, path: str | PathLike[str], *, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path`` in the format its suffix names (``.png`` if none), atomically.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : path-like
        Output file; its directory is created if needed.
    dpi : int
        Resolution of raster formats.

    Returns
    -------
    pathlib.Path
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    from .files import atomic_output

    with _style(), atomic_output(out) as tmp:
        fig.savefig(tmp, format=out.suffix[1:].lower() or "png", dpi=dpi, metadata=None)
    return out


def _safe_stem(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "controller"


def save_shift_figures(
    results_by_controller: Mapping[str, Results],
    signals: ShiftSignals | Mapping[str, ShiftSignals],
    out_dir: str | PathLike[str],
    *,
    prefix: str = "shift",
    window: tuple[float, float] | None = None,
    formats: Sequence[str] = ("png", "svg"),
) -> dict[str, list[Path]]:
    """One :func:`shift_diagram` per controller and, for two or more, their :func:`overlay`; PNG and SVG.

    Files are ``<out_dir>/<prefix>_<controller>.png|svg`` and ``<out_dir>/<prefix>_overlay.png|svg``
    (characters other than letters, digits, ``-_.`` in a controller name become ``_``).  A single
    controller gets no overlay (it would repeat its diagram).  The output torque, acceleration and
    jerk panels of all figures share one scale (:func:`shared_limits`).  ``formats`` is
    :func:`save_figure`'s (the same files whichever of them are written in one call).

    Returns
    -------
    dict of str to list of pathlib.Path
        Controller name (and ``"overlay"``) -> ``[png, svg]`` (those of ``formats``).
    """
    figures = shift_figures(results_by_controller, signals, out_dir, prefix=prefix, window=window)
    return {name: save_figure(fig, stem, formats=formats) for name, (fig, stem) in figures.items()}


def shift_figures(
    results_by_controller: Mapping[str, Results],
    signals: ShiftSignals | Mapping[str, ShiftSignals],
    out_dir: str | PathLike[str],
    *,
    prefix: str = "shift",
    window: tuple[float, float] | None = None,
) -> dict[str, tuple[Figure, Path]]:
    """The figures :func:`save_shift_figures` writes, drawn but not saved, each with its path stem.

    Returns
    -------
    dict of str to tuple of (matplotlib.figure.Figure, pathlib.Path)
        Controller name (and ``"overlay"``) -> the figure and ``<out_dir>/<prefix>_<name>``.
    """
    out = Path(out_dir)
    figures: dict[str, tuple[Figure, Path]] = {}
    limits = shared_limits(results_by_controller, signals, window=window)
    for name, res in results_by_controller.items():
        sig = signals if isinstance(signals, ShiftSignals) else signals[name]
        title = f"{operating_point_title(res)} - {name}"
        fig = shift_diagram(res, signals=sig, title=title, window=window, limits=limits)
        figures[name] = fig, out / f"{prefix}_{_safe_stem(name)}"
    if len(results_by_controller) > 1:
        fig = overlay(results_by_controller, signals, window=window, limits=limits)
        figures["overlay"] = fig, out / f"{prefix}_overlay"
    return figures
