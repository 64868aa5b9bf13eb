"""Experiment 3: robustness of the nominally tuned shift controllers to plant and estimate errors.

The nominal 3 -> 4 power-on upshift (:data:`bondshift.experiments.NOMINAL`, target speed
phase 0.4 s) with one error at a time (:data:`PERTURBATIONS`):

* **friction coefficient** +-20 %, plant only (:attr:`ShiftScenario.friction_scale`): every
  clutch transmits 0.8 / 1.2 times the torque the controller commands, statically and
  while slipping; the capacity signals ``cap(..)`` the controllers read stay the commanded
  ones (a TCU converts torque to pressure with the nominal coefficient);
* **actuator lag** x2, plant only (:attr:`ShiftScenario.actuator_lag_scale`): the hydraulic
  pressure time constant 60 ms instead of 30 ms; the MPC's prediction model keeps 30 ms;
* **engine-torque estimate** +-20 % (:class:`BiasedEngineTorque`): the TCU's engine-torque
  signal is off by the factor throughout -- at planning (the controller is built for the
  biased operating torque: levels, feedforward, the ramp's open-loop levels) and in every
  sample (the measurement ``e(engine_torque)`` is scaled before the controller sees it);
  the driver's pedal, and so the real torque, is the nominal one.

Controllers: those of the head to head (:func:`bondshift.experiments.make_controller`:
``ramp``, ``pid``, ``mpc``, ``mimo_mpc``, ...) and ``pid/default`` (shown as "PID (13)"): the
same ``pid`` with its tuning for every shift type (``shift_control/tunings/pid.toml``, tuned
over 13 shifts) instead of its 3 -> 4 tuning.  Each row has the metrics of the head to head plus their ratio to
the same controller's nominal run.  This extends :func:`bondshift.experiments.robustness`
(another friction law in the plant); :func:`main` prints both.

Run ``python -m bondshift.robustness [--markdown]``; results in ``docs/experiments.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from shift_control.registry import label
from simulator import Command, Measurement

from .experiments import CONTROLLERS, NOMINAL, ROW_KEYS, _extra_metrics, make_controller
from .scenarios import ShiftScenario, final_swap, run_shift
from .text_table import text_table

__all__ = [
    "CONTROLLER_KINDS",
    "LABELS",
    "PERTURBATIONS",
    "RATIO_KEYS",
    "BiasedEngineTorque",
    "Perturbation",
    "RobustnessError",
    "display",
    "format_rows",
    "main",
    "perturbed_run",
    "robustness_table",
]

CONTROLLER_KINDS = (*CONTROLLERS, "pid/default")
"""Controllers of the experiment: registry ids, those of the head to head (:data:`bondshift.experiments.CONTROLLERS`,
built by :func:`bondshift.experiments.make_controller`), and ``"pid/default"``: ``pid`` with its tuning for every
shift type (``pid.toml``, tuned over 13 shifts) instead of its 3 -> 4 tuning; ``id/tuning`` in general."""

LABELS = {"pid/default": "PID (13)"}
"""Display labels of the keys that are not plain ids (:func:`display`)."""

RATIO_KEYS = ("speed_phase_s", "peak_jerk_mps3", "clutch_energy_J", "output_torque_dip_pct")
"""Metrics also given as the ratio to the controller's nominal run."""


class RobustnessError(ValueError):
    """A perturbation or controller the experiment cannot run (the message names the field and the allowed values)."""


@dataclass(frozen=True)
class Perturbation:
    """One model error.

    Attributes
    ----------
    name
        Label of the row.
    friction_scale
        Plant's friction coefficient over the nominal [-] (> 0).
    actuator_lag_scale
        Plant's hydraulic time constant over the nominal [-] (> 0).
    torque_estimate_scale
        The controller's engine-torque estimate over the true torque [-] (> 0).
    """

    name: str
    friction_scale: float = 1.0
    actuator_lag_scale: float = 1.0
    torque_estimate_scale: float = 1.0

    def __post_init__(self):
        for f in ("friction_scale", "actuator_lag_scale", "torque_estimate_scale"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise RobustnessError(f"perturbation {self.name!r}: {f} must be a positive number, found {v!r}")

    def plant(self, scenario: ShiftScenario) -> ShiftScenario:
        """``scenario`` with this plant error (friction and actuator lag)."""
        return replace(scenario, friction_scale=self.friction_scale, actuator_lag_scale=self.actuator_lag_scale)


PERTURBATIONS = (
    Perturbation("nominal"),
    Perturbation("mu -20 %", friction_scale=0.8),
    Perturbation("mu +20 %", friction_scale=1.2),
    Perturbation("actuator lag x2", actuator_lag_scale=2.0),
    Perturbation("T_e estimate -20 %", torque_estimate_scale=0.8),
    Perturbation("T_e estimate +20 %", torque_estimate_scale=1.2),
)
"""The cases of the experiment, the nominal one first."""


class BiasedEngineTorque:
    """A controller that sees the engine torque scaled by ``scale``; the driver's pedal passes unchanged.

    ``controller(meas)`` gets the measurement with ``signal`` multiplied by ``scale``; the
    returned command's ``pedal`` input is replaced by ``pedal`` (the controller was built
    for a biased operating point, whose pedal is not the driver's).  Every other attribute
    (``log``, ``stats``, ``trace``, ...) is the wrapped controller's.

    Parameters
    ----------
    controller
        ``controller(meas) -> simulator.Command``.
    scale
        Estimate over the true torque [-].
    pedal
        The driver's pedal [-].
    signal
        The measured engine-torque signal.
    """

    def __init__(self, controller, scale: float, pedal: float, signal: str = "e(engine_torque)"):
        self.inner, self.scale, self.pedal, self.signal = controller, float(scale), float(pedal), signal

    def __call__(self, meas: Measurement) -> Command:
        """One sample of the wrapped controller on the biased measurement."""
        signals = dict(meas.signals)
        signals[self.signal] = self.scale * signals[self.signal]
        cmd = self.inner(Measurement(meas.time, signals, meas.locked))
        return Command({**cmd.inputs, "pedal": self.pedal}, cmd.capacity)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def _controller(kind: str, belief: ShiftScenario, duration: float):
    controller, _, tuning = kind.partition("/")
    return make_controller(controller, belief, duration, tuning_name=tuning or None)


def display(kind: str) -> str:
    """The display label of a key of :data:`CONTROLLER_KINDS` (``"pid/default"`` -> ``"PID (13)"``)."""
    if kind in LABELS:
        return LABELS[kind]
    return label(kind.partition("/")[0])


def perturbed_run(kind: str, perturbation: Perturbation, scenario: ShiftScenario = NOMINAL,
                  duration: float = 0.4) -> dict:
    """One controller on ``scenario`` with one error; the metrics of the head to head.

    Returns
    -------
    dict
        ``controller``, ``case``, the :data:`bondshift.experiments.ROW_KEYS` metrics,
        ``speed_tracking_rms_rads``, ``phase_timeouts``, ``completed`` (oncoming locked and
        offgoing released at the end), ``wall_time_s`` and ``error`` (the message if the
        simulation failed, else ``""``).

    Raises
    ------
    RobustnessError
        For an unknown controller.
    """
    if kind not in CONTROLLER_KINDS:
        raise RobustnessError(f"unknown controller {kind!r}; controllers are {list(CONTROLLER_KINDS)}")
    plant = perturbation.plant(scenario)
    row = {"controller": kind, "case": perturbation.name, "error": ""}
    belief = replace(plant, engine_torque=plant.engine_torque * perturbation.torque_estimate_scale)
    ctl = _controller(kind, belief, duration)
    if perturbation.torque_estimate_scale != 1.0:
        ctl = BiasedEngineTorque(ctl, perturbation.torque_estimate_scale, plant.pedal)
    t0 = time.perf_counter()
    try:
        run = run_shift(plant, ctl, kind)
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    inner = getattr(ctl, "inner", ctl)
    m = dict(run.metrics)
    m.update(_extra_metrics(run, inner))
    row.update({k: m[k] for k in (*ROW_KEYS, "speed_tracking_rms_rads", "phase_timeouts")})
    if kind == "ramp":
        row["phase_timeouts"] = inner.timeouts
    row["completed"] = all(final_swap(run))
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def robustness_table(perturbations: Sequence[Perturbation] = PERTURBATIONS,
                     controllers: Sequence[str] = CONTROLLER_KINDS, scenario: ShiftScenario = NOMINAL,
                     duration: float = 0.4) -> list[dict]:
    """:func:`perturbed_run` for every case and controller, with ``vs_nominal`` ratios.

    ``vs_nominal`` maps each of :data:`RATIO_KEYS` to the row's value over the same
    controller's value in the case named ``"nominal"`` (run if not among ``perturbations``).

    Raises
    ------
    RobustnessError
        For an unknown controller or two perturbations with the same name.
    """
    names = [p.name for p in perturbations]
    if len(set(names)) != len(names):
        raise RobustnessError(f"perturbation names must be unique, found {names}")
    cases = list(perturbations)
    if "nominal" not in names:
        cases.insert(0, Perturbation("nominal"))
    rows = [perturbed_run(k, p, scenario, duration) for p in cases for k in controllers]
    nominal = {r["controller"]: r for r in rows if r["case"] == "nominal"}
    for r in rows:
        base = nominal[r["controller"]]
        if not r["error"] and not base["error"]:
            r["vs_nominal"] = {k: r[k] / base[k] if base[k] else math.nan for k in RATIO_KEYS}
    return [r for r in rows if r["case"] in names]


def format_rows(rows: Sequence[Mapping], *, markdown: bool = False) -> str:
    """The rows as a table: metrics, then the ratios to the nominal run."""
    head = ["case", "controller", "speed [s]", "jerk pk", "E_cl [J]", "dip %", "tracking rms", "viol", "timeouts",
            "done", "speed/nom", "jerk/nom", "E/nom", "dip/nom"]
    body = []
    for r in rows:
        if r["error"]:
            body.append([r["case"], display(r["controller"]), f"failed: {r['error'][:70]}", *[""] * 11])
            continue
        ratios = r.get("vs_nominal", {})
        body.append([r["case"], display(r["controller"]), _num(r["speed_phase_s"]), _num(r["peak_jerk_mps3"]),
                     _num(r["clutch_energy_J"], 0), _num(r["output_torque_dip_pct"], 1),
                     _num(r["speed_tracking_rms_rads"]), str(r["constraint_violations"]), str(r["phase_timeouts"]),
                     "yes" if r["completed"] else "no", *(_num(ratios.get(k, math.nan)) for k in RATIO_KEYS)])
    return text_table(head, body, markdown=markdown, align="right")


def _num(x, digits: int = 2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bondshift.robustness [--markdown]``: experiment 3 (and the friction-law rows)."""
    import argparse
    import datetime

    from .experiments import machine_note, robustness

    ap = argparse.ArgumentParser(prog="python -m bondshift.robustness", description=main.__doc__)
    ap.add_argument("--markdown", action="store_true", help="a Markdown table")
    ap.add_argument("--no-friction-laws", action="store_true", help="leave out the Stribeck/viscous rows")
    args = ap.parse_args(argv)
    print(f"{datetime.date.today().isoformat()}, {machine_note()}")
    t0 = time.perf_counter()
    rows = robustness_table()
    print(format_rows(rows, markdown=args.markdown))
    print(f"wall {time.perf_counter() - t0:.1f} s")
    if not args.no_friction_laws:
        for r in robustness():
            print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()})
    print(machine_note())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
