"""Shift diagrams and drive-cycle overviews of simulation results (matplotlib only, no pyplot).

* :func:`shift_diagram` -- one controller's shift in four stacked panels on a shared time axis:
  speeds [rpm] (input shaft, target profile, oncoming and offgoing slip); clutch torques [N m]
  (oncoming and offgoing, requested dashed, actual solid); engine torque [N m]; output torque
  [N m] with the filtered vehicle jerk [m/s³] on a twin axis.  The shift phases are shaded in
  alternating light colours and labelled above the top panel; mode switches are thin vertical
  lines named after their element.
* :func:`overlay` -- the same panels for several controllers, one colour per controller (targets
  as translucent bands), with a phase strip on top showing each controller's phases.
* :func:`cycle_overview` -- pedal [%], gear and vehicle speed [km/h] of a drive cycle.
* :func:`save_figure` -- PNG (120 dpi) and SVG (text kept as text, so it is searchable).
* :func:`save_shift_figures` -- one diagram per controller plus the overlay, saved.

Which signal plays which role is given by a :class:`ShiftSignals`; :meth:`ShiftSignals.for_elements`
fills in the names of the tidy shift results (``w_<el>``, ``tau_<el>``, ``cap_<el>``,
``w_turbine_rpm``, ``tau_engine``, ``tau_shaft``, ``a_vehicle``; templates can be changed).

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
from dataclasses import dataclass, fields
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
    "OVERLAY_FIGSIZE",
    "PHASE_COLOURS",
    "SHIFT_FIGSIZE",
    "STYLE",
    "PlotError",
    "ShiftSignals",
    "cycle_overview",
    "overlay",
    "save_figure",
    "save_shift_figures",
    "shift_diagram",
]

DPI = 120
"""Resolution of saved PNG files [dots per inch]."""

SHIFT_FIGSIZE = (8.0, 9.0)
"""Size of a :func:`shift_diagram` [in]: 960 x 1080 pixels at :data:`DPI`."""

OVERLAY_FIGSIZE = (8.0, 10.0)
"""Size of an :func:`overlay` [in]: 960 x 1200 pixels at :data:`DPI`."""

CYCLE_FIGSIZE = (10.0, 6.0)
"""Size of a :func:`cycle_overview` [in]: 1200 x 720 pixels at :data:`DPI`."""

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

_CYCLE_SHIFT_COLOUR = "#d0d0d0"  # shifts in a drive cycle: one grey, visible at the cycle's time scale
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
    target_speed : str or None
        The controller's target profile (of the input speed or the controlled slip).
    oncoming_slip, offgoing_slip : str or None
        Slip speeds of the oncoming and offgoing shift elements.
    oncoming_torque, offgoing_torque : str or None
        Torques the elements transmit (actual).
    oncoming_request, offgoing_request : str or None
        Torques (capacities) the controller requests.
    engine_torque : str or None
        Engine (or input) torque.
    output_torque : str or None
        Output-shaft torque.
    vehicle_acceleration : str or None
        Longitudinal vehicle acceleration [m/s²], differentiated and low-pass filtered into the
        jerk (:func:`simulator.metrics.jerk`).
    """

    input_speed: str | None = None
    target_speed: str | None = None
    oncoming_slip: str | None = None
    offgoing_slip: str | None = None
    oncoming_torque: str | None = None
    oncoming_request: str | None = None
    offgoing_torque: str | None = None
    offgoing_request: str | None = None
    engine_torque: str | None = None
    output_torque: str | None = None
    vehicle_acceleration: str | None = None

    @classmethod
    def for_elements(
        cls,
        oncoming: str,
        offgoing: str,
        *,
        input_speed: str | None = "w_turbine_rpm",
        target_speed: str | None = None,
        engine_torque: str | None = "tau_engine",
        output_torque: str | None = "tau_shaft",
        vehicle_acceleration: str | None = "a_vehicle",
        slip: str = "w_{}",
        torque: str = "tau_{}",
        request: str = "cap_{}",
    ) -> ShiftSignals:
        """The roles for a shift from element ``offgoing`` to element ``oncoming``.

        The defaults are the names of the tidy shift results of :mod:`bondshift.scenarios`
        (slip ``w_<el>``, actual torque ``tau_<el>``, request ``cap_<el>``); for the raw
        simulator output pass ``request="cap({})"`` and the raw shaft names.

        Parameters
        ----------
        oncoming, offgoing : str
            Element names, e.g. ``"Cl2"`` and ``"Br1"``.
        input_speed, target_speed, engine_torque, output_torque, vehicle_acceleration : str or None
            Signal names of these roles (None: not drawn).
        slip, torque, request : str
            ``str.format`` templates for an element's slip, actual and requested torque.

        Returns
        -------
        ShiftSignals

        Examples
        --------
        >>> ShiftSignals.for_elements("Cl2", "Br1").oncoming_request
        'cap_Cl2'
        >>> ShiftSignals.for_elements("Cl2", "Br1", request="cap({})").offgoing_request
        'cap(Br1)'
        """
        return cls(
            input_speed=input_speed,
            target_speed=target_speed,
            oncoming_slip=slip.format(oncoming),
            offgoing_slip=slip.format(offgoing),
            oncoming_torque=torque.format(oncoming),
            oncoming_request=request.format(oncoming),
            offgoing_torque=torque.format(offgoing),
            offgoing_request=request.format(offgoing),
            engine_torque=engine_torque,
            output_torque=output_torque,
            vehicle_acceleration=vehicle_acceleration,
        )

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


# role -> (legend label, colour in a single diagram, line style, quantity)
_ROLES: dict[str, _Role] = {
    "input_speed": _Role("input shaft", _BLACK, "-", "speed"),
    "target_speed": _Role("target", "0.2", (0, (5, 2)), "speed", 1.2, 4.0),  # on top of the slip it tracks
    "oncoming_slip": _Role("oncoming slip", _BLUE, "-", "speed"),
    "offgoing_slip": _Role("offgoing slip", _VERMILLION, "-", "speed"),
    "oncoming_torque": _Role("oncoming actual", _BLUE, "-", "torque"),
    "oncoming_request": _Role("oncoming request", _BLUE, (0, (4, 2)), "torque", 1.0),
    "offgoing_torque": _Role("offgoing actual", _VERMILLION, "-", "torque"),
    "offgoing_request": _Role("offgoing request", _VERMILLION, (0, (4, 2)), "torque", 1.0),
    "engine_torque": _Role("engine", _GREEN, "-", "torque"),
    "output_torque": _Role("output", _BLACK, "-", "torque"),
}

# the role line styles of an overlay (colour is the controller's)
_OVERLAY_STYLES: dict[str, Any] = {
    "input_speed": "-",
    "target_speed": "-",  # a wide translucent band (_OVERLAY_BAND) the tracking slip runs inside
    "oncoming_slip": (0, (5, 2)),
    "offgoing_slip": (0, (6, 2, 1, 2)),
    "oncoming_torque": "-",
    "oncoming_request": (0, (1, 1.5)),
    "offgoing_torque": (0, (5, 2)),
    "offgoing_request": (0, (6, 2, 1, 2)),
    "engine_torque": "-",
    "output_torque": "-",
    "jerk": (0, (4, 1.5)),
}

# roles drawn as a wide translucent band under the lines (a target the other lines follow): (width, alpha)
_OVERLAY_BAND: dict[str, tuple[float, float]] = {"target_speed": (5.0, 0.3)}


def _overlay_line(role: str) -> dict[str, Any]:
    """Line style, width, transparency and z-order of ``role`` in an :func:`overlay`."""
    if role in _OVERLAY_BAND:
        width, alpha = _OVERLAY_BAND[role]
        return {"linestyle": _OVERLAY_STYLES[role], "linewidth": width, "alpha": alpha, "zorder": 2.5,
                "solid_capstyle": "butt"}
    return {"linestyle": _OVERLAY_STYLES[role], "linewidth": 1.2, "zorder": 3.0}


_PANELS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("speed [rpm]", ("input_speed", "target_speed", "oncoming_slip", "offgoing_slip")),
    ("clutch torque [N m]", ("oncoming_torque", "oncoming_request", "offgoing_torque", "offgoing_request")),
    ("engine torque [N m]", ("engine_torque",)),
    ("output torque [N m]", ("output_torque",)),
)
_JERK_LABEL = "jerk [m/s³]"
_QUANTITY_UNITS = {"speed": (_SPEED_UNITS, "rpm"), "torque": (_TORQUE_UNITS, "N m")}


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


def _meta_name(results: Results, key: str) -> str | None:
    """``metadata[key]`` as a name: the string itself, or the ``name``/``kind`` of a mapping."""
    value = results.metadata.get(key)
    if isinstance(value, Mapping):
        value = value.get("name") or value.get("kind")
    return value if isinstance(value, str) and value else None


def _default_title(results: Results, fallback: str = "shift") -> str:
    parts = [p for p in (_meta_name(results, "scenario"), _meta_name(results, "controller")) if p]
    return " - ".join(parts) if parts else fallback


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
    handles = list(handles) if handles is not None else ax.get_legend_handles_labels()[0]
    if handles:
        ax.legend(handles=handles, loc=kwargs.pop("loc", "best"), ncols=kwargs.pop("ncols", 2), **kwargs)


def _twin_jerk(ax: Axes) -> Axes:
    """A twin axis for the jerk, drawn *below* ``ax`` so that ``ax``'s legend covers the jerk line."""
    twin = ax.twinx()
    twin.set_ylabel(_JERK_LABEL)
    twin.grid(False)
    twin.spines["right"].set_visible(True)
    ax.set_zorder(twin.get_zorder() + 1)
    ax.patch.set_visible(False)  # the twin (and anything shaded on it) shows through
    return twin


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
    figsize: tuple[float, float] = SHIFT_FIGSIZE,
) -> Figure:
    """One controller's shift in four stacked panels sharing the time axis.

    Panels, top to bottom: speeds [rpm]; clutch torques [N m] (actual solid, requested dashed;
    oncoming blue, offgoing vermillion); engine torque [N m]; output torque [N m] with the
    filtered jerk [m/s³] on a twin axis.  Phases are shaded and labelled above the top panel,
    mode switches drawn as thin dashed lines named after their element.

    Parameters
    ----------
    results : Results
        One simulation run.
    signals : ShiftSignals
        The signal of each role; roles set to None are left out (a panel without any signal
        says "not recorded").
    title : str, optional
        Figure title; default from ``results.metadata`` (``scenario``, ``controller``).
    window : (float, float), optional
        Time range shown [s]; default the whole record.
    jerk_cutoff_hz : float
        Low-pass cut-off of the jerk (see :func:`simulator.metrics.jerk`).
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
        axes = fig.subplots(len(_PANELS), 1, sharex=True, gridspec_kw={"height_ratios": [1.3, 1.2, 0.8, 1.1]})
        for ax, (ylabel, panel_roles) in zip(axes, _PANELS, strict=True):
            ax.set_ylabel(ylabel)
            drawn = [r for r in panel_roles if r in roles]
            for role in drawn:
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
            if ax is not axes[-1]:
                if drawn:
                    _legend(ax)
                else:
                    _no_data(ax, ylabel.split(" [")[0])
        # bottom panel: output torque and jerk
        bottom = axes[-1]
        handles = list(bottom.get_legend_handles_labels()[0])
        j = _jerk(results, signals, jerk_cutoff_hz)
        shaded = list(axes)
        if isinstance(j, tuple):
            twin = _twin_jerk(bottom)
            shaded[-1] = twin  # the bottom axis is transparent and above its twin: shade beneath both
            (line,) = twin.plot(
                j[0], j[1], color=_PURPLE, linewidth=1.1, label=f"jerk ({jerk_cutoff_hz:g} Hz low-pass)", zorder=3
            )
            line.set_gid("line-jerk")
            handles.append(line)
        elif isinstance(j, str):
            handles.append(Line2D([], [], color="none", label="jerk: n/a (record too short or too coarse)"))
        if handles:
            _legend(bottom, handles)
        else:
            _no_data(bottom, "output torque and jerk")
        bottom.set_xlabel("time [s]")
        _shade_phases(shaded, results, label=True)
        _mark_switches(axes, results)
        _xlim(bottom, [results], window)
        fig.suptitle(title if title is not None else _default_title(results))
    return fig


def overlay(
    results_by_controller: Mapping[str, Results],
    signals: ShiftSignals | Mapping[str, ShiftSignals],
    *,
    title: str | None = None,
    window: tuple[float, float] | None = None,
    jerk_cutoff_hz: float = 10.0,
    figsize: tuple[float, float] = OVERLAY_FIGSIZE,
) -> Figure:
    """Several controllers' shifts overlaid: the panels of :func:`shift_diagram`, one colour each.

    A strip on top shows each controller's phases (one row per controller, labelled) and its
    mode switches (ticks).  Line styles tell the roles apart (explained per panel, in black;
    a target is a wide translucent band in the controller's colour, which the tracking slip runs in);
    the figure legend at the bottom maps colours to controllers.  Each drawn line has the gid
    ``"<controller>/<role>"`` (``role`` is a :class:`ShiftSignals` field or ``"jerk"``).

    Parameters
    ----------
    results_by_controller : mapping of str to Results
        Controller name -> its run, in display order.
    signals : ShiftSignals or mapping of str to ShiftSignals
        One set of roles for all controllers, or one per controller.
    title : str, optional
        Default: ``"<scenario>: controllers compared"`` from the first run's metadata.
    window : (float, float), optional
        Time range shown [s]; default the union of the records.
    jerk_cutoff_hz : float
        Low-pass cut-off of the jerk.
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
    with _style():
        fig = Figure(figsize=figsize, layout="constrained")
        axes = fig.subplots(
            1 + len(_PANELS),
            1,
            sharex=True,
            gridspec_kw={"height_ratios": [0.18 + 0.12 * len(names), 1.3, 1.2, 0.8, 1.1]},
        )
        strip, panels = axes[0], axes[1:]
        used_roles: dict[int, list[str]] = {i: [] for i in range(len(panels))}
        twin = None
        jerk_drawn = False
        for name in names:
            res, sig = results_by_controller[name], signals_of(name)
            roles = sig.present(res)
            for k, (_, panel_roles) in enumerate(_PANELS):
                for role in panel_roles:
                    if role not in roles:
                        continue
                    (line,) = panels[k].plot(
                        res.time,
                        _role_values(res, sig, role),
                        color=colours[name],
                        label=f"{name}: {_ROLES[role].label}",
                        **_overlay_line(role),
                    )
                    line.set_gid(f"{name}/{role}")
                    if role not in used_roles[k]:
                        used_roles[k].append(role)
            j = _jerk(res, sig, jerk_cutoff_hz)
            if isinstance(j, tuple):
                if twin is None:
                    twin = _twin_jerk(panels[-1])
                (line,) = twin.plot(
                    j[0], j[1], color=colours[name], linestyle=_OVERLAY_STYLES["jerk"], linewidth=1.0,
                    label=f"{name}: jerk", zorder=3,
                )  # fmt: skip
                line.set_gid(f"{name}/jerk")
                jerk_drawn = True
        for k, (ylabel, _) in enumerate(_PANELS):
            ax = panels[k]
            ax.set_ylabel(ylabel)
            keys = [
                Line2D([], [], color="0.2", label=_ROLES[r].label, **_overlay_line(r)) for r in used_roles[k]
            ]
            if k == len(_PANELS) - 1 and jerk_drawn:
                keys.append(
                    Line2D(
                        [], [], color="0.2", linestyle=_OVERLAY_STYLES["jerk"], label=f"jerk ({jerk_cutoff_hz:g} Hz)"
                    )
                )
            if keys:
                _legend(ax, keys)
            else:
                _no_data(ax, ylabel.split(" [")[0])
        panels[-1].set_xlabel("time [s]")
        _phase_strip(strip, results_by_controller, colours)
        _xlim(panels[-1], list(results_by_controller.values()), window)
        fig.legend(
            handles=[Patch(facecolor=colours[n], edgecolor="none", label=n) for n in names],
            loc="outside lower center",
            ncols=min(len(names), 6),
            frameon=False,
            fontsize=8.5,
        )
        first = results_by_controller[names[0]]
        fig.suptitle(
            title if title is not None else f"{_meta_name(first, 'scenario') or 'shift'}: controllers compared"
        )
    return fig


def _phase_strip(ax: Axes, results_by_controller: Mapping[str, Results], colours: Mapping[str, str]) -> None:
    """One row per controller: its phases as labelled bars, its mode switches as ticks."""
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
        if res.mode_switches:
            ax.plot(
                [s.time for s in res.mode_switches], [row] * len(res.mode_switches), linestyle="none", marker="|",
                markersize=9, color=colours[name],
            )  # fmt: skip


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


# ---------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------


def save_figure(fig: Figure, stem_path: str | PathLike[str], *, dpi: int = DPI) -> list[Path]:
    """Write ``<stem>.png`` (``dpi``) and ``<stem>.svg``; return both paths, PNG first.

    A suffix ``.png``, ``.svg`` or ``.pdf`` on ``stem_path`` is dropped (``shift.png`` ->
    ``shift.png`` and ``shift.svg``); other dots are kept (``shift_3.4`` -> ``shift_3.4.png``).
    The directory is created if needed.  The PNG is ``figsize * dpi`` pixels (no tight
    cropping); the SVG keeps text as ``<text>`` elements and carries no date, so it is
    reproducible and searchable.  Each file is written atomically
    (:func:`bondshift.files.atomic_output`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    stem_path : path-like
        Output path without suffix.
    dpi : int
        PNG resolution.

    Returns
    -------
    list of pathlib.Path
        ``[png, svg]``.
    """
    stem = Path(stem_path)
    if stem.suffix.lower() in (".png", ".svg", ".pdf"):
        stem = stem.with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    png, svg = Path(f"{stem}.png"), Path(f"{stem}.svg")
    from .files import atomic_output  # a killed run leaves the old figure or the new one, never 0 bytes

    with _style():
        with atomic_output(png) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
        with atomic_output(svg) as tmp:
            fig.savefig(tmp, format="svg", metadata={"Date": None})
    return [png, svg]


def _safe_stem(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "controller"


def save_shift_figures(
    results_by_controller: Mapping[str, Results],
    signals: ShiftSignals | Mapping[str, ShiftSignals],
    out_dir: str | PathLike[str],
    *,
    prefix: str = "shift",
    window: tuple[float, float] | None = None,
) -> dict[str, list[Path]]:
    """One :func:`shift_diagram` per controller and their :func:`overlay`, saved as PNG and SVG.

    Files are ``<out_dir>/<prefix>_<controller>.png|svg`` and ``<out_dir>/<prefix>_overlay.png|svg``
    (characters other than letters, digits, ``-_.`` in a controller name become ``_``).

    Returns
    -------
    dict of str to list of pathlib.Path
        Controller name (and ``"overlay"``) -> ``[png, svg]``.
    """
    out = Path(out_dir)
    saved: dict[str, list[Path]] = {}
    for name, res in results_by_controller.items():
        sig = signals if isinstance(signals, ShiftSignals) else signals[name]
        title = f"{_meta_name(res, 'scenario') or 'shift'} - {name}"
        fig = shift_diagram(res, signals=sig, title=title, window=window)
        saved[name] = save_figure(fig, out / f"{prefix}_{_safe_stem(name)}")
    saved["overlay"] = save_figure(overlay(results_by_controller, signals, window=window), out / f"{prefix}_overlay")
    return saved
