r"""Shift-to-shift adaptation: what a TCU learns per shift and operating point, and the file it keeps it in.

After every shift the measured result (:class:`~shift_control.estimation.ShiftObservation`)
updates the **cell** of that shift and operating point (:func:`cell_key`: the gear pair, the
input torque and the engine speed in bands).  A cell holds (:class:`CellState`):

``torque_bias``
    :math:`\beta`, the true engine torque per unit of the told one [-];
``friction_gain``
    :math:`\mu`, the oncoming clutch's friction gain [-], predicted for the next shift (the level
    plus the trend, below);
``friction_trend``, ``friction_last``
    :math:`\delta`, the friction gain's change per shift [-/shift] (the slow drift of a warming or
    wearing pack), and the last accepted observation :math:`\mu_{o}` it is measured from [-];
``offgoing_gain``
    the friction gain the offgoing clutch's pressure is computed with [-] (lowered, i.e. more
    pressure, after a flare: the offgoing clutch let go before the oncoming one held);
``fill_offset_s``
    the fill time's (kiss point's) offset from the nominal [s];
``handover_offset_s``
    the torque-phase handover's offset from the planned one [s] (longer after a flare, back
    towards zero after clean shifts);
``time_constant_s``
    :math:`\tau`, the time constant of the clutch actuators' pressure lag [s], identified from the
    oncoming clutch's requests and measured capacity
    (:func:`shift_control.actuator_adaptation.identify_time_constant`) and compensated in the next
    shift (:class:`~shift_control.actuator_adaptation.LagCompensatingController`); a property of
    the hydraulics rather than of the operating point, kept per cell so that every shift learns its
    own elements' circuit.

A cell also records the clutches of its shift (``oncoming_clutch``, ``offgoing_clutch``,
``acting_clutch``), how many shifts it ``accepted`` and the weight its estimates were learnt
with (``estimate_weight``): a cell never learnt starts from what the learnt cells know of its
shift, its packs and its engine (:mod:`shift_control.cell_prior`, :meth:`AdaptationState.start`),
not from the nominal values.

Update rules (:class:`AdaptationRules`), per quantity :math:`x` with the observed :math:`x_o`:

.. math::

    x \leftarrow \operatorname{clip}\big(x + \operatorname{clip}(g\,(x_o - x), -\Delta, \Delta),\;
    x_{min}, x_{max}\big),

with the learning gain :math:`g`, the largest step per shift :math:`\Delta` and the bounds
(:math:`\tau` with its own gain and step, and only from a shift that identified it within
``lag_max_std``).  The friction gain follows a drift: the trend is the exponentially weighted
mean of the observed increments, :math:`\delta \leftarrow \operatorname{clip}(\delta + h\,(\mu_o -
\mu_{o,last} - \delta), \pm\delta_{max})` (from the second accepted shift on; increments of
observations, not residuals of the prediction, so that a step of the friction, caught within
one shift by the online estimate, teaches no trend), and the gain stored for the next shift is
:math:`\operatorname{clip}(\mu + \operatorname{clip}(g(\mu_o - \mu), \pm\Delta) + \delta_a,\;
\mu_{min}, \mu_{max})` with :math:`\delta_a = \delta` when :math:`|\delta| \ge \delta_{min}`
and 0 else (an estimate's shift-to-shift scatter is not a drift).  The two estimates come from
one filter and are learnt or kept together: converged (standard deviations at most ``max_std``)
at :math:`g`; weak (up to ``weak_std``) in a power-on shift at :math:`g\,\sigma_c^2/(\sigma_c^2 +
\sigma_o^2)` (:meth:`AdaptationRules.weak_weight`, :attr:`UpdateReport.weight`); otherwise not
converged, and both are kept (:attr:`UpdateReport.kept`).  The rest of the shift is learnt in
either case.  A shift is
**rejected** (nothing learnt, the reason recorded) when it was disturbed (a pedal change: the
caller's flag) or when a converged estimate is an outlier:
:math:`|x_o - x| > k\,\sqrt{\sigma_o^2 + \sigma_c^2}` with the cell's own uncertainty
:math:`\sigma_c = \max(\sigma_{floor}, \sigma_0/\sqrt{1 + n})` after :math:`n` accepted shifts
(a new cell accepts what a converged estimate says; a learnt one refuses a jump); the same test
with :math:`\sigma_{c,\tau} = \max(\sigma_{floor,\tau}, \sigma_{0,\tau}/\sqrt{1 + n})` for :math:`\tau`.

The state is a JSON file (:meth:`AdaptationState.save`, :func:`load_state`) with
``format = "bondshift.adaptation"``, a ``schema`` version and the gearbox it was learnt on,
written atomically (a temporary file in the same folder, flushed, ``os.replace``).  Loading
refuses, with an :class:`AdaptationError` naming the key, a file of another format, schema
version or gearbox, a missing or unknown key, and any value outside the bounds the rules allow
(never clipped): a file is taken whole or not at all.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from gearbox_models.actuator import DEFAULT_ACTUATOR

from .actuator_adaptation import TimeConstantEstimate
from .cell_prior import CellPrior, ShiftElements, prior_cell
from .errors import ShiftControlError
from .estimation import ShiftObservation

__all__ = [
    "FORMAT",
    "SCHEMA_VERSION",
    "AdaptationError",
    "AdaptationRules",
    "AdaptationState",
    "CellState",
    "UpdateReport",
    "cell_key",
    "load_state",
]

FORMAT = "bondshift.adaptation"
SCHEMA_VERSION = 4
"""Version of the file's layout; a file of another version is refused (no silent migration).

Schema 2 added ``time_constant_s`` to every cell, schema 3 ``friction_trend`` and ``friction_last``, schema 4
``oncoming_clutch``, ``offgoing_clutch``, ``acting_clutch``, ``accepted`` and ``estimate_weight``."""

_ELEMENT_KEYS = ("the keys 'oncoming_clutch', 'offgoing_clutch', 'acting_clutch', 'accepted' and 'estimate_weight' "
                 "(what a new cell learns from) to every cell")
_SCHEMA_CHANGES = {
    1: "schema 2 added the key 'time_constant_s' (the actuator's learnt time constant) to every cell, schema 3 "
       "'friction_trend' and 'friction_last', schema 4 " + _ELEMENT_KEYS,
    2: "schema 3 added the keys 'friction_trend' and 'friction_last' (the friction gain's drift) to every cell, "
       "schema 4 " + _ELEMENT_KEYS,
    3: "schema 4 added " + _ELEMENT_KEYS}

TORQUE_BAND = 50.0
"""Width of a cell's input-torque band [N m]."""
SPEED_BAND = 500.0
"""Width of a cell's engine-speed band [rpm]."""


class AdaptationError(ShiftControlError):
    """A bad adaptation file or value; the message names the file and the key."""


def cell_key(from_gear: str, to_gear: str, input_torque: float, engine_speed_rpm: float,
             shift_type: str = "") -> str:
    """The cell of a shift: ``"3-4@250Nm@2500rpm"``, with a type ``"3-4/POUS@250Nm@2500rpm"``.

    The torque is the told one (the TCU's signal, so that learning the bias does not move the cell); bands
    :data:`TORQUE_BAND` and :data:`SPEED_BAND` wide, torque and speed at the centre of their bands.  Fields
    after ``@`` are operating-point bands (more may be added the same way).
    """
    for name, v in (("input_torque", input_torque), ("engine_speed_rpm", engine_speed_rpm)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise AdaptationError(f"cell {name} must be a finite number, found {v!r}")
    tq = TORQUE_BAND * (math.floor(input_torque / TORQUE_BAND) + 0.5)
    sp = SPEED_BAND * (math.floor(engine_speed_rpm / SPEED_BAND) + 0.5)
    kind = f"/{shift_type}" if shift_type else ""
    return f"{from_gear}-{to_gear}{kind}@{tq:g}Nm@{sp:g}rpm"


_ELEMENT_FIELDS = ("oncoming_clutch", "offgoing_clutch", "acting_clutch")
_QUANTITIES = ("torque_bias", "friction_gain", "offgoing_gain", "fill_offset_s", "handover_offset_s",
               "time_constant_s", "friction_trend", "friction_last")


@dataclass(frozen=True)
class CellState:
    """What one cell has learnt (see the module docstring); ``shifts`` that taught its estimates, ``rejected`` refused,
    ``accepted`` every shift that taught something (its measured quantities at least), ``estimate_weight`` the summed
    weight its estimates were learnt with (1 per converged shift, the weak weight per weak one, 0 when kept); the
    clutches of its shift (element names, ``""`` until a shift told them)."""

    torque_bias: float = 1.0
    friction_gain: float = 1.0
    offgoing_gain: float = 1.0
    fill_offset_s: float = 0.0
    handover_offset_s: float = 0.0
    time_constant_s: float = DEFAULT_ACTUATOR.time_constant
    friction_trend: float = 0.0
    friction_last: float = 1.0
    shifts: int = 0
    rejected: int = 0
    accepted: int = 0
    estimate_weight: float = 0.0
    oncoming_clutch: str = ""
    offgoing_clutch: str = ""
    acting_clutch: str = ""


@dataclass(frozen=True)
class AdaptationRules:
    """Gains, steps, bounds and the outlier test of the update (see the module docstring).

    Attributes
    ----------
    gain
        Learning gain :math:`g` of the estimated gains (0 < g <= 1).
    max_step
        Largest change of ``torque_bias`` / ``friction_gain`` / ``offgoing_gain`` per shift [-].
    bounds
        ``(low, high)`` per quantity; a file value outside them is refused.
    max_std
        An estimate with at most this standard deviation is converged: both are learnt at the gain
        :math:`g`.
    weak_std
        An estimate with a standard deviation above ``max_std`` and at most ``weak_std`` is weak: both
        are learnt together at the gain :math:`g\\,\\sigma_c^2 / (\\sigma_c^2 + \\sigma_o^2)`
        (:meth:`weak_weight`) where the shift tells them apart
        (:attr:`~shift_control.estimation.ShiftObservation.separable`: power-on); above it, or in a
        power-off shift, an estimate is not converged and both are kept (the rest of the shift is
        learnt either way).  Measured (experiment 5, 2 rpm of noise): the 4 -> 3 kick-down under
        friction +20 % estimates 1.14 with a std of 0.09 and, keeping it, ran every shift at 2.90 x
        nominal with 10 violation samples; the coast shifts' weak estimates, learnt, took five rows of
        the 4 -> 5 PFUS and 3 -> 2 PFDS from met to missed.
    outlier_sigma, prior_std, floor_std
        :math:`k`, :math:`\\sigma_0`, :math:`\\sigma_{floor}` of the outlier test.
    flare_rpm
        A torque-phase flare above this [rpm] means the offgoing clutch let go too early.
    offgoing_step
        Relative decrease of ``offgoing_gain`` after such a flare.
    fill_gain, fill_step
        Gain and largest step [s] of ``fill_offset_s`` on the measured kiss-point delay.
    handover_per_rpm, handover_step, handover_decay
        ``handover_offset_s`` grows by ``handover_per_rpm`` [s/rpm] of flare (at most
        ``handover_step`` [s]) and shrinks by the fraction ``handover_decay`` after a clean shift.
    lag_gain, lag_step
        Gain and largest step [s] of ``time_constant_s`` per shift.
    lag_max_std
        A time constant identified with a larger standard deviation [s] is not learnt (the rest of
        the shift is).
    lag_prior_std, lag_floor_std
        :math:`\\sigma_{0,\\tau}`, :math:`\\sigma_{floor,\\tau}` [s] of its outlier test.
    trend_gain, trend_min
        :math:`h` of the friction trend's mean (0 < h <= 1) and :math:`\\delta_{min}` [-/shift], the
        least trend applied: the online estimate of a constant friction scatters by about 0.002 from
        shift to shift (experiment 5, nominal and actuator-lag sequences), so that with h = 0.5 the
        trend's own scatter is about 0.0016 and 0.005 is 3 of its sigma.  :math:`\\delta_{max}` is
        ``bounds["friction_trend"]``.
    """

    gain: float = 0.8
    max_step: float = 0.15
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=lambda: {
        "torque_bias": (0.6, 1.6), "friction_gain": (0.6, 1.6), "offgoing_gain": (0.5, 1.6),
        "fill_offset_s": (-0.06, 0.06), "handover_offset_s": (-0.03, 0.05), "time_constant_s": (0.01, 0.2),
        "friction_trend": (-0.03, 0.03), "friction_last": (0.5, 1.6)})
    max_std: float = 0.08
    weak_std: float = 0.2
    outlier_sigma: float = 4.0
    prior_std: float = 0.2
    floor_std: float = 0.03
    flare_rpm: float = 15.0
    offgoing_step: float = 0.08
    fill_gain: float = 0.8
    fill_step: float = 0.02
    handover_per_rpm: float = 1e-4
    handover_step: float = 0.01
    handover_decay: float = 1.0
    lag_gain: float = 0.8
    lag_step: float = 0.015
    lag_max_std: float = 0.005
    lag_prior_std: float = 0.02
    lag_floor_std: float = 0.004
    trend_gain: float = 0.5
    trend_min: float = 0.005

    def __post_init__(self):
        for f in fields(self):
            if f.name == "bounds":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise AdaptationError(f"adaptation rule {f.name} must be a non-negative number, found {v!r}")
        for name in ("gain", "fill_gain", "lag_gain", "trend_gain"):
            if not 0 < getattr(self, name) <= 1:
                raise AdaptationError(f"adaptation rule {name} must be in (0, 1], found {getattr(self, name)!r}")
        if self.weak_std < self.max_std:
            raise AdaptationError(f"adaptation rule weak_std ({self.weak_std!r}) must not be below max_std "
                                  f"({self.max_std!r})")
        missing = set(_QUANTITIES) - set(self.bounds)
        if missing:
            raise AdaptationError(f"adaptation rule bounds has no entry for {sorted(missing)}")
        for k, (lo, hi) in self.bounds.items():
            if not lo < hi:
                raise AdaptationError(f"adaptation rule bounds[{k!r}] must be (low, high) with low < high, "
                                      f"found {(lo, hi)!r}")

    def cell_std(self, shifts: int) -> float:
        """:math:`\\sigma_c` of a cell after ``shifts`` accepted shifts."""
        return max(self.floor_std, self.prior_std / math.sqrt(1.0 + shifts))

    def weak_weight(self, std: float, shifts: int) -> float:
        """The factor on :math:`g` for an estimate of standard deviation ``std``: 1 when converged (``std <=
        max_std``), else the Kalman weight :math:`\\sigma_c^2 / (\\sigma_c^2 + \\sigma_o^2)` of the cell's
        uncertainty after ``shifts`` against the estimate's."""
        if std <= self.max_std:
            return 1.0
        c = self.cell_std(shifts)
        return c * c / (c * c + std * std)

    def lag_std(self, shifts: int) -> float:
        """:math:`\\sigma_{c,\\tau}` [s] of a cell's time constant after ``shifts`` accepted shifts."""
        return max(self.lag_floor_std, self.lag_prior_std / math.sqrt(1.0 + shifts))


@dataclass(frozen=True)
class UpdateReport:
    """The outcome of one update: ``accepted``, the ``reason`` when not (or what was ``kept`` or weak), the cell
    ``before`` and ``after``; ``kept`` names the estimates an accepted shift did not learn (not converged), ``weight``
    the factor its estimates were learnt with (below 1: weak, :meth:`AdaptationRules.weak_weight`)."""

    cell: str
    accepted: bool
    reason: str
    before: CellState
    after: CellState
    kept: tuple[str, ...] = ()
    weight: float = 1.0


def _step(x: float, target: float, gain: float, limit: float, bounds: tuple[float, float]) -> float:
    d = max(-limit, min(limit, gain * (target - x)))
    return max(bounds[0], min(bounds[1], x + d))


@dataclass
class AdaptationState:
    """The learnt cells of one gearbox (see the module docstring).

    Attributes
    ----------
    gearbox
        Name of the gearbox the values belong to (a file of another gearbox is refused).
    cells
        Cell key (:func:`cell_key`) -> :class:`CellState`.
    rules
        :class:`AdaptationRules` (not stored: the loader's rules check the file).
    share
        Whether a cell never learnt starts from what the learnt cells know (:meth:`start`); False: from the
        nominal values (each cell learns alone, as before schema 4; not stored).
    """

    gearbox: str
    cells: dict[str, CellState] = field(default_factory=dict)
    rules: AdaptationRules = field(default_factory=AdaptationRules)
    share: bool = True

    def cell(self, key: str) -> CellState:
        """The state of ``key`` (a fresh :class:`CellState` when never learnt)."""
        return self.cells.get(key, CellState())

    def start(self, key: str, elements: ShiftElements | None = None) -> CellPrior:
        """Where the coming shift of cell ``key`` starts: the cell when learnt, else the prior the learnt cells give
        (:func:`shift_control.cell_prior.prior_cell`; ``elements`` are the shift's clutches, None: only cells of the
        same shift are used; with ``share`` False the nominal values)."""
        if elements is not None and not isinstance(elements, ShiftElements):
            raise AdaptationError(f"elements must be ShiftElements or None, found {type(elements).__name__}")
        if not self.share:
            return prior_cell({key: self.cells[key]} if key in self.cells else {}, key, None, CellState(),
                              (TORQUE_BAND, SPEED_BAND), self.rules.bounds["offgoing_gain"][0])
        return prior_cell(self.cells, key, elements, CellState(), (TORQUE_BAND, SPEED_BAND),
                          self.rules.bounds["offgoing_gain"][0])

    def update(self, key: str, obs: ShiftObservation, lag: TimeConstantEstimate | None = None,
               elements: ShiftElements | None = None) -> UpdateReport:
        """Learn from one shift's observation (bounded steps; disturbed or outlier shifts rejected).

        ``lag`` is the actuator time constant the shift identified (None: not measured, kept).
        The two estimates come from one filter and are learnt or kept together (in a coast shift
        friction and engine drag act alike on the input, so one held at its old value would make
        the other absorb its error): converged ones at the gain :math:`g`, weak ones (a standard
        deviation between ``max_std`` and ``weak_std``, in a power-on shift) at :math:`g` times the
        Kalman weight :meth:`AdaptationRules.weak_weight` of the larger one, without a step of the
        friction trend; when one did not converge both are kept.  The rest of the shift (the measured kiss point,
        the flare, the time constant) is learnt in every accepted shift.  Only a shift whose
        estimates both converged counts in ``shifts`` (the cell's uncertainty of them,
        :meth:`AdaptationRules.cell_std`).
        A cell never learnt steps from its prior (:meth:`start`, with ``elements``, which the cell then records).
        """
        if not isinstance(obs, ShiftObservation):
            raise AdaptationError(f"observation must be a ShiftObservation, found {type(obs).__name__}")
        if lag is not None and not isinstance(lag, TimeConstantEstimate):
            raise AdaptationError(f"lag must be a TimeConstantEstimate or None, found {type(lag).__name__}")
        r, before = self.rules, self.start(key, elements).cell
        if elements is not None:
            before = replace(before, oncoming_clutch=elements.oncoming, offgoing_clutch=elements.offgoing,
                             acting_clutch=elements.acting)
        unconverged = self._unconverged(obs)
        refusal = self._refusal(before, obs, unconverged) or self._lag_rejection(before, lag)
        if refusal:
            after = replace(before, rejected=before.rejected + 1)
            self.cells[key] = after
            return UpdateReport(key, False, refusal, before, after)
        b, new = r.bounds, {}
        weight = 1.0 if unconverged else r.weak_weight(max(obs.torque_bias_std, obs.friction_gain_std), before.shifts)
        if not unconverged:  # one filter gave both: learnt together (one held, the other absorbs its error)
            new["torque_bias"] = _step(before.torque_bias, obs.torque_bias, weight * r.gain, r.max_step,
                                       b["torque_bias"])
            new.update(self._friction(before, obs.friction_gain, weight))
        off, hand = before.offgoing_gain, before.handover_offset_s
        if obs.flare_rpm > r.flare_rpm:
            off = max(b["offgoing_gain"][0], off * (1.0 - r.offgoing_step))
            hand = min(b["handover_offset_s"][1], hand + min(r.handover_step, r.handover_per_rpm * obs.flare_rpm))
        else:
            hand = hand * (1.0 - r.handover_decay)
        # the offgoing pack is never assumed stronger than the oncoming one's learnt gain (a strong offgoing
        # pressure costs little, a weak one flares)
        off = min(off, max(new.get("friction_gain", before.friction_gain), b["offgoing_gain"][0]))
        new["offgoing_gain"] = off
        new["handover_offset_s"] = hand
        fill = before.fill_offset_s
        if math.isfinite(obs.fill_delay_s):
            fill = _step(fill, obs.fill_delay_s, r.fill_gain, r.fill_step, b["fill_offset_s"])
        new["fill_offset_s"] = fill
        new["time_constant_s"] = self._lag_step(before, lag) if self._lag_usable(lag) else before.time_constant_s
        converged = not unconverged and weight == 1.0
        after = replace(before, **new, shifts=before.shifts + (1 if converged else 0), accepted=before.accepted + 1,
                        estimate_weight=before.estimate_weight + (0.0 if unconverged else weight))
        self.cells[key] = after
        kept = ("torque_bias", "friction_gain") if unconverged else ()
        if unconverged:
            reason = "; ".join(unconverged.values()) + ": torque_bias and friction_gain kept"
        elif not converged:
            reason = f"weak estimates ({self._weak_text(obs)}): learnt at weight {weight:.2f}"
        else:
            reason = ""
        return UpdateReport(key, True, reason, before, after, kept, weight)

    def _weak_text(self, obs: ShiftObservation) -> str:
        return ", ".join(f"{name} std {std:.3f}" for name, _, std in self._estimates(obs) if std > self.rules.max_std)

    def _friction(self, cell: CellState, observed: float, weight: float = 1.0) -> dict[str, float]:
        """The friction gain for the next shift: level step (the gain times ``weight``) plus the drift's trend
        (module docstring); a weak observation (``weight`` < 1) moves the level only, not the trend's record."""
        r, b = self.rules, self.rules.bounds
        lo, hi = b["friction_trend"]
        trend, last = cell.friction_trend, cell.friction_last
        if weight == 1.0:
            if cell.shifts >= 1:  # an increment needs a previous observation
                trend = max(lo, min(hi, trend + r.trend_gain * (observed - cell.friction_last - trend)))
            last = observed
        level = _step(cell.friction_gain, observed, weight * r.gain, r.max_step, b["friction_gain"])
        applied = trend if abs(trend) >= r.trend_min else 0.0
        mu_lo, mu_hi = b["friction_gain"]
        last_lo, last_hi = b["friction_last"]
        return {"friction_gain": max(mu_lo, min(mu_hi, level + applied)), "friction_trend": trend,
                "friction_last": max(last_lo, min(last_hi, last))}

    @staticmethod
    def _estimates(obs: ShiftObservation) -> tuple[tuple[str, float, float], ...]:
        return (("torque_bias", obs.torque_bias, obs.torque_bias_std),
                ("friction_gain", obs.friction_gain, obs.friction_gain_std))

    def _unconverged(self, obs: ShiftObservation) -> dict[str, str]:
        """The estimates of ``obs`` that did not converge (name -> why): not finite, their std above ``weak_std``, or
        above ``max_std`` in a shift that does not tell them apart (``obs.separable``: a power-off shift)."""
        out = {}
        r = self.rules
        for name, value, std in self._estimates(obs):
            if not (math.isfinite(value) and math.isfinite(std)):
                out[name] = f"{name} estimate not finite"
            elif std > r.weak_std:
                out[name] = f"{name} estimate not converged (std {std:.3f} > {r.weak_std:g})"
            elif std > r.max_std and not obs.separable:
                out[name] = (f"{name} estimate not converged (std {std:.3f} > {r.max_std:g}, and a power-off shift "
                             "does not tell the engine's drag from the clutch's friction)")
        return out

    def _refusal(self, cell: CellState, obs: ShiftObservation, unconverged: Mapping[str, str]) -> str:
        """Why the shift teaches nothing ("" if it teaches): disturbed, or a converged estimate (one not in
        ``unconverged``, :meth:`_unconverged`) is an outlier."""
        r = self.rules
        if obs.disturbed:
            return "disturbed shift (pedal change)"
        for name, value, std in self._estimates(obs):
            if name in unconverged:
                continue
            spread = r.outlier_sigma * math.hypot(std, r.cell_std(cell.shifts))
            if abs(value - getattr(cell, name)) > spread:
                return (f"outlier: {name} {value:.3f} is more than {r.outlier_sigma:g} sigma ({spread:.3f}) from "
                        f"the learnt {getattr(cell, name):.3f}")
        return ""

    def _lag_usable(self, lag: TimeConstantEstimate | None) -> bool:
        return lag is not None and lag.identified and lag.std_s <= self.rules.lag_max_std

    def _lag_step(self, cell: CellState, lag: TimeConstantEstimate) -> float:
        r = self.rules
        return _step(cell.time_constant_s, lag.time_constant_s, r.lag_gain, r.lag_step, r.bounds["time_constant_s"])

    def _lag_rejection(self, cell: CellState, lag: TimeConstantEstimate | None) -> str:
        r = self.rules
        if not self._lag_usable(lag):
            return ""  # not measured well enough: kept, the rest of the shift is learnt
        spread = r.outlier_sigma * math.hypot(lag.std_s, r.lag_std(cell.shifts))
        if abs(lag.time_constant_s - cell.time_constant_s) > spread:
            return (f"outlier: time_constant_s {lag.time_constant_s:.4f} s is more than {r.outlier_sigma:g} sigma "
                    f"({spread:.4f} s) from the learnt {cell.time_constant_s:.4f} s")
        return ""

    # --- the file -----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The JSON document (see the module docstring)."""
        return {"format": FORMAT, "schema": SCHEMA_VERSION, "gearbox": self.gearbox,
                "cells": {k: asdict(v) for k, v in sorted(self.cells.items())}}

    def save(self, path: str | os.PathLike) -> Path:
        """Write the state to ``path`` atomically (temporary file in the same folder, fsync, rename)."""
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def from_dict(cls, doc: object, *, gearbox: str, rules: AdaptationRules | None = None,
                  source: str = "adaptation state") -> AdaptationState:
        """Validate a document whole (every key, type and bound) and build the state; :class:`AdaptationError` else."""
        rules = rules or AdaptationRules()
        if not isinstance(doc, dict):
            raise AdaptationError(f"{source}: the document must be a JSON object, found {type(doc).__name__}")
        if doc.get("format") != FORMAT:
            raise AdaptationError(f"{source}: key 'format' must be {FORMAT!r}, found {doc.get('format')!r}")
        if doc.get("schema") != SCHEMA_VERSION:
            old = doc.get("schema")
            why = _SCHEMA_CHANGES.get(old) if isinstance(old, int) and not isinstance(old, bool) else None
            raise AdaptationError(f"{source}: key 'schema' is {old!r}; this version reads schema {SCHEMA_VERSION} "
                                  f"only{f' ({why})' if why else ''}; refused, not migrated: remove the file to "
                                  "learn afresh")
        if doc.get("gearbox") != gearbox:
            raise AdaptationError(f"{source}: key 'gearbox' is {doc.get('gearbox')!r}, learnt on another gearbox "
                                  f"than {gearbox!r}; refused")
        unknown = set(doc) - {"format", "schema", "gearbox", "cells"}
        if unknown:
            raise AdaptationError(f"{source}: unknown key(s) {sorted(unknown)}")
        cells = doc.get("cells")
        if not isinstance(cells, dict):
            raise AdaptationError(f"{source}: key 'cells' must be an object, found {type(cells).__name__}")
        out = {}
        names = {f.name for f in fields(CellState)}
        for key, value in cells.items():
            where = f"{source}: cells[{key!r}]"
            if not isinstance(value, dict):
                raise AdaptationError(f"{where} must be an object")
            if set(value) != names:
                raise AdaptationError(f"{where}: keys must be {sorted(names)}; missing {sorted(names - set(value))}, "
                                      f"unknown {sorted(set(value) - names)}")
            for n in ("shifts", "rejected", "accepted"):
                v = value[n]
                if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                    raise AdaptationError(f"{where}.{n} must be an integer >= 0, found {v!r}")
            for n in _QUANTITIES:
                v = value[n]
                lo, hi = rules.bounds[n]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise AdaptationError(f"{where}.{n} must be a finite number, found {v!r}")
                if not lo <= v <= hi:
                    raise AdaptationError(f"{where}.{n} = {v!r} is outside the bounds [{lo:g}, {hi:g}] the "
                                          f"adaptation allows; refused, not clipped")
            v = value["estimate_weight"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise AdaptationError(f"{where}.estimate_weight must be a finite number >= 0, found {v!r}")
            for n in _ELEMENT_FIELDS:
                if not isinstance(value[n], str):
                    raise AdaptationError(f"{where}.{n} must be an element name (a string, '' when not known), "
                                          f"found {value[n]!r}")
            out[key] = CellState(**{n: (float(value[n]) if n in (*_QUANTITIES, "estimate_weight") else value[n])
                                    for n in names})
        return cls(gearbox=gearbox, cells=out, rules=rules)


def load_state(path: str | os.PathLike, *, gearbox: str, rules: AdaptationRules | None = None) -> AdaptationState:
    """Read an adaptation file written by :meth:`AdaptationState.save` (checked whole, or refused)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise AdaptationError(f"adaptation file {path}: cannot be read ({exc.strerror or exc})") from None
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise AdaptationError(f"adaptation file {path}: not valid JSON ({exc}); corrupt, refused") from None
    return AdaptationState.from_dict(doc, gearbox=gearbox, rules=rules, source=f"adaptation file {path}")
