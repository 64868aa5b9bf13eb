"""Open-loop ramp shift control: the thesis' baseline.

A power-on upshift (TSS) with time-based ramps:

* ``PREP`` (``t_prep``): the oncoming clutch is filled at a low request, the offgoing one
  is lowered to ``offgoing_margin`` times the torque it carries;
* ``TORQUE`` (``t_torque``): the oncoming request ramps up to the torque it carries in the
  new gear while the offgoing request ramps down to zero (the handover);
* ``SPEED`` (until the oncoming clutch locks, at most ``t_speed_max``): the oncoming request
  is its static torque plus the inertia torque that brings the input speed down in
  ``t_speed``, and the engine torque is cut by ``cut_fraction``;
* ``REINST`` (``t_reinst``): the engine torque is restored and the oncoming clutch clamped.

All levels are numbers fixed when the controller is built (from the derived static
torques of the two gears); nothing symbolic runs per sample.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from .phases import Phase

__all__ = ["PhaseLog", "RampSettings", "RampShiftController"]


@dataclass(frozen=True)
class RampSettings:
    """Timing and levels of the ramp shift (times [s], torques [N m])."""

    t_start: float = 0.1
    t_prep: float = 0.12
    t_torque: float = 0.2
    t_speed: float = 0.4
    t_speed_max: float = 1.0
    t_reinst: float = 0.15
    fill_request: float = 20.0
    offgoing_margin: float = 1.3
    cut_fraction: float = 0.3
    clamp: float = 1.5

    def __post_init__(self):
        for name in ("t_prep", "t_torque", "t_speed", "t_speed_max", "t_reinst"):
            if getattr(self, name) <= 0:
                raise ValueError(f"ramp setting {name} must be positive, found {getattr(self, name)}")
        if not 0 <= self.cut_fraction < 1:
            raise ValueError(f"cut_fraction must be in [0, 1), found {self.cut_fraction}")


@dataclass
class PhaseLog:
    """Phase boundaries as the controller saw them: ``(phase, start time)``."""

    entries: list[tuple[str, float]] = field(default_factory=list)

    def enter(self, phase: Phase, t: float) -> None:
        """Record entering ``phase`` at ``t``."""
        if not self.entries or self.entries[-1][0] != phase.value:
            self.entries.append((phase.value, t))

    def intervals(self, t_end: float) -> list[tuple[str, float, float]]:
        """``(phase, start, end)`` for every phase entered."""
        out = []
        for i, (name, start) in enumerate(self.entries):
            end = self.entries[i + 1][1] if i + 1 < len(self.entries) else t_end
            out.append((name, start, end))
        return out


class RampShiftController:
    """Open-loop ramps for a power-on upshift.

    Parameters
    ----------
    oncoming, offgoing, staying
        Element names (as the plant knows them).
    oncoming_static, offgoing_static
        Torque each carries per unit input torque in the new / old gear [-] (derived).
    input_inertia
        Inertia reflected to the input shaft in the speed phase [kg m^2].
    input_torque
        Input (turbine) torque before the shift [N m].
    speed_drop
        Input-speed change from the old to the new gear at the shift point [rad/s].
    inputs
        External inputs held during the shift (e.g. ``{"pedal": 0.7}``); the intervention
        is written to ``intervention_input``.
    capacity_limit
        Largest capacity that may be requested per element [N m].
    """

    def __init__(
        self,
        oncoming: str,
        offgoing: str,
        staying: tuple[str, ...],
        oncoming_static: float,
        offgoing_static: float,
        input_inertia: float,
        input_torque: float,
        speed_drop: float,
        inputs: Mapping[str, float] | None = None,
        intervention_input: str = "tau_int",
        capacity_limit: Mapping[str, float] | None = None,
        settings: RampSettings = RampSettings(),
    ):
        self.oncoming, self.offgoing, self.staying = oncoming, offgoing, tuple(staying)
        self.on_static = oncoming_static * input_torque
        self.off_static = offgoing_static * input_torque
        self.inertia_torque = input_inertia * abs(speed_drop) / settings.t_speed
        self.input_torque = input_torque
        self.inputs = dict(inputs or {})
        self.intervention_input = intervention_input
        self.limit = dict(capacity_limit or {})
        self.s = settings
        self.log = PhaseLog()
        self.phase = Phase.PREP
        self._speed_start = None
        self._reinst_start = None

    def _cap(self, name: str, value: float) -> float:
        return max(0.0, min(value, self.limit.get(name, float("inf"))))

    def __call__(self, meas):
        """One sample: a :class:`simulator.Command` for the measurement ``meas``."""
        from simulator import Command

        t, s = meas.time, self.s
        t0 = s.t_start
        t1, t2 = t0 + s.t_prep, t0 + s.t_prep + s.t_torque
        hold_off = s.offgoing_margin * self.off_static
        clamp_on = s.clamp * self.on_static
        cut = 0.0
        if t < t0:
            on, off = 0.0, s.clamp * self.off_static
        elif t < t1:
            self.phase = Phase.PREP
            on, off = s.fill_request, hold_off
        elif t < t2:
            self.phase = Phase.TORQUE
            r = (t - t1) / s.t_torque
            on, off = r * self.on_static, (1 - r) * hold_off
        elif self.phase in (Phase.PREP, Phase.TORQUE, Phase.SPEED) and self._synchronised(meas, t, t2):
            self.phase = Phase.SPEED
            on, off = self.on_static + self.inertia_torque, 0.0
            cut = s.cut_fraction * self.input_torque
        else:
            if self._reinst_start is None:
                self._reinst_start = t
                self.phase = Phase.REINST
            r = min(1.0, (t - self._reinst_start) / s.t_reinst)
            on, off = self.on_static + r * (clamp_on - self.on_static), 0.0
            cut = (1 - r) * s.cut_fraction * self.input_torque
            if r >= 1.0:
                self.phase = Phase.DONE
        if t >= t0:
            self.log.enter(self.phase, t)
        cap = {self.oncoming: self._cap(self.oncoming, on), self.offgoing: self._cap(self.offgoing, off)}
        for e in self.staying:
            cap[e] = self.limit.get(e, 1e4)
        inputs = dict(self.inputs)
        inputs[self.intervention_input] = cut
        return Command(inputs, cap)

    def _synchronised(self, meas, t: float, t_speed_start: float) -> bool:
        """True while the speed phase goes on (oncoming still slipping, before the timeout)."""
        if self._speed_start is None:
            self._speed_start = t_speed_start
        if t - self._speed_start > self.s.t_speed_max:
            return False
        return self.oncoming not in meas.locked
