"""Prediction models and model inversions of a shift, derived from the shift's modes.

:func:`speed_phase_model` builds the MPC's linear prediction model from the derived
speed-phase mode of the shift (:class:`SpeedPhaseShift`: the locked elements, the acting and
other clutches as inputs, the input and output speeds as outputs); :class:`ModelInversion`
gives the inputs that make a derived mode follow a planned motion.  Nothing here names an
element: everything comes from the gearbox and the shift's plan.
"""

from __future__ import annotations

import math
from functools import cache, lru_cache
from typing import NamedTuple

import numpy as np

from controllers.mpc import LinearPredictionModel

__all__ = [
    "OUTPUT_NAMES",
    "ModelInversion",
    "SpeedPhaseShift",
    "gearbox_inputs",
    "mode_functions",
    "model_disturbances",
    "slows_input",
    "speed_phase_model",
    "vehicle_output_inertia",
]

OUTPUT_NAMES = ("w_in", "w_out")
"""Names of the prediction model's outputs: the gearbox input and output speeds [rad/s]."""
"""The prediction model's outputs: the gearbox input and output speeds [rad/s], whatever the gearbox."""




class SpeedPhaseShift(NamedTuple):
    """The elements of a single-swap shift the prediction model and the inversion are derived for.

    Attributes
    ----------
    staying
        The elements locked through the shift (the speed-phase mode locks only these).
    offgoing, oncoming
        The released and the applied element.
    acting
        The element whose torque is the speed phase's MV: the oncoming one in a TSS shift (the
        default, ``""``), the offgoing one in an STS shift (:attr:`~shift_control.strategy.ShiftPlan.acting`).
    sign
        Sign of the acting element's slip in the speed phase (+1 or -1): a capacity :math:`T_a \\ge 0`
        is the torque :math:`\\operatorname{sgn}(\\omega_a)\\,T_a` on the model's input ``tau_<acting>``.
    """

    staying: tuple[str, ...]
    offgoing: str
    oncoming: str
    acting: str = ""
    sign: float = 1.0

    @classmethod
    def of(cls, plan) -> SpeedPhaseShift:
        """The shift of a :class:`~shift_control.strategy.ShiftPlan` (acting element and its slip sign included).

        The sign of the acting element's slip follows from the speed-phase motion (staying locked,
        output held, :class:`~shift_control.strategy.SpeedPhaseMotion`): the oncoming element slips
        as :math:`g_{on}(i_{old} - i_{new})\\,\\omega_{out}` at the phase's start, the offgoing one as
        :math:`g_{off}(i_{new} - i_{old})\\,\\omega_{out}` once the input has left the old gear, with
        :math:`g_{off} = 1/k_{off}` (virtual work: the element that alone holds the motion carries
        :math:`1/g` times the input torque, its static torque in the gear it closes).
        """
        staying = tuple(sorted(plan.staying))
        if plan.torque_first:
            sign = math.copysign(1.0, plan.oncoming_slip_gain * (plan.from_ratio - plan.to_ratio))
            if sign > 0:  # the POUS case of the 3 -> 4 shift: the tuple as before
                return cls(staying, plan.offgoing, plan.oncoming)
            return cls(staying, plan.offgoing, plan.oncoming, plan.oncoming, sign)
        sign = math.copysign(1.0, (plan.to_ratio - plan.from_ratio) / plan.offgoing_static)
        return cls(staying, plan.offgoing, plan.oncoming, plan.offgoing, sign)

    @property
    def mv(self) -> str:
        """The acting element (the oncoming one when ``acting`` is empty)."""
        return self.acting or self.oncoming

    @property
    def other(self) -> str:
        """The other swapped element (a measured disturbance in the speed phase)."""
        return self.offgoing if self.mv == self.oncoming else self.oncoming


def _default_shift(params) -> SpeedPhaseShift:
    """The 3 -> 4 shift of the powertrain's gearbox (the thesis' case with the seven-speed)."""
    from gearbox_models.shift_table import shift_elements_of_shift

    off, on, stay = shift_elements_of_shift("3", "4", params.gearbox)
    return SpeedPhaseShift(tuple(sorted(stay)), off, on)


def _gearbox_inputs(gb) -> tuple[str, ...]:
    return (*(f"tau_{e}" for e in gb.element_names), "tau_out", "tau_in")


def vehicle_output_inertia(params) -> float:
    """The vehicle's inertia seen at the gearbox output [kg m^2]: :math:`(m r_w^2 + J_w) / i_{fd}^2`.

    The car's mass :math:`m` [kg] at the rolling radius :math:`r_w` [m] and the wheels' inertia
    :math:`J_w` [kg m^2], through the final drive :math:`i_{fd}` (the half shafts taken as rigid).
    """
    return (params.vehicle_mass * params.wheel_radius ** 2 + params.wheel_inertia) / params.final_drive_ratio ** 2


@cache
def _gearbox_functions(params, locked: tuple[str, ...], output_inertia: float = 0.0, reactions: tuple[str, ...] = ()):
    """Generated functions of a gearbox mode (``locked`` elements), engine side lumped into the input member
    and ``output_inertia`` [kg m^2] (the vehicle, :func:`vehicle_output_inertia`; 0: none) into the output member.

    Outputs :data:`OUTPUT_NAMES`, then ``e(<element>)`` of each of ``reactions`` (locked elements: their reaction
    torques [N m])."""
    from dataclasses import replace

    from codegen import make_functions

    gb = params.gearbox
    inertias = dict(gb.inertias)
    inertias[gb.input] = inertias[gb.input] + params.engine_pump_inertia + params.turbine_inertia
    if output_inertia:
        inertias[gb.output] = inertias[gb.output] + float(output_inertia)
    graph = replace(gb, inertias=tuple(inertias.items())).bond_graph()
    outputs = dict(zip(OUTPUT_NAMES, (f"f({gb.inertia_element(gb.input)})", f"f({gb.inertia_element(gb.output)})"),
                       strict=True))
    outputs.update({f"e({e})": f"e({e})" for e in reactions})
    name = "_".join(("".join(c if c.isalnum() else "_" for c in gb.name), "mode", *locked,
                     *(("vehicle",) if output_inertia else ()), *(("reactions", *reactions) if reactions else ())))
    return make_functions(graph.derive({e: "locked" for e in locked}), outputs, parameters={}, jacobians=False,
                          inputs=list(_gearbox_inputs(gb)), name=name)


def mode_functions(params, locked, output_inertia: float = 0.0, reactions=()):
    """The generated functions (:class:`~codegen.functions.ModeFunctions`) of the gearbox mode that locks ``locked``:
    inputs :math:`u = (T_{e_1}, \\dots, T_{out}, T_{in})` (every element's torque, the output's, the engine's, with
    the engine side lumped into the input member and ``output_inertia`` [kg m^2] into the output member), outputs
    :data:`OUTPUT_NAMES` and then ``e(<element>)`` of each of ``reactions`` (locked elements' reaction torques [N m]).
    Cached per powertrain and arguments."""
    return _gearbox_functions(params, tuple(sorted(locked)), float(output_inertia), tuple(reactions))


def gearbox_inputs(gearbox) -> tuple[str, ...]:
    """Names of :func:`mode_functions`' inputs, in order: ``tau_<element>`` of every element, ``tau_out``,
    ``tau_in``."""
    return _gearbox_inputs(gearbox)


class ModelInversion:
    """Actuator torques for a planned output torque, from the derived gearbox modes of a shift (3 -> 4 by default).

    The generated functions of two modes (engine, pump and turbine inertia lumped into R3)
    give the output-speed map :math:`\\dot y = C B u` (:math:`C A = 0`: no damping inside the
    gearbox), with :math:`y = (\\omega_{R3}, \\omega_{R2})` and
    :math:`u = (T_{Cl1}, .., T_{out}, T_{in})`:

    * torque phase, ``{Cl2, Cl3}`` locked (one degree of freedom): the engine torque for which
      the output accelerates at the expected rate under the planned output torque and the
      measured oncoming torque, :math:`T_{in} = (\\dot\\omega_{out} - b_{1} T_1 - b_{out}
      T_{out}) / b_{in}` (the row of :math:`\\omega_{R2}`);
    * speed phase, ``{Cl2}`` locked (two): the oncoming torque and the engine torque that give
      the profile's input acceleration and the expected output acceleration under the
      planned output torque, a 2 x 2 solve.

    Unlike :class:`~shift_control.trajectory.StaticInversion` this keeps the inertia of every
    gearbox member (the decelerating planetary members load the output in the speed phase).
    The oncoming torque is its capacity :math:`T_1 \\ge 0`: its column is taken with the sign of
    the element's slip (``SpeedPhaseShift.sign``).
    """

    def __init__(self, params=None, shift: SpeedPhaseShift | None = None):
        from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN

        params = DEFAULT_POWERTRAIN if params is None else params
        shift = _default_shift(params) if shift is None else shift
        names = _gearbox_inputs(params.gearbox)
        i1, iout, iin = (names.index(n) for n in (f"tau_{shift.oncoming}", "tau_out", "tau_in"))
        # the oncoming torque T_1 >= 0 is the torque sign * T_1 on the element (sign of its slip)
        sign = shift.sign if shift.mv == shift.oncoming else 1.0
        _, B, C, _ = _gearbox_functions(params, tuple(sorted((*shift.staying, shift.offgoing)))).continuous()
        row = (C @ B)[1]
        self._torque = (sign * row[i1], row[iout], row[iin])
        _, B, C, _ = _gearbox_functions(params, shift.staying).continuous()
        CB = C @ B
        self._M = np.array([[sign * CB[0, i1], CB[0, iin]], [sign * CB[1, i1], CB[1, iin]]])
        self._Minv = np.linalg.inv(self._M)
        self._b_out = CB[:, iout]

    def torque_phase_engine(self, output_torque: float, oncoming: float, output_acceleration: float = 0.0) -> float:
        """Engine torque [N m] in the torque phase (class docstring)."""
        b1, bout, bin_ = self._torque
        return (output_acceleration - b1 * oncoming - bout * output_torque) / bin_

    def speed_phase(self, output_torque, input_acceleration, output_acceleration=0.0):
        """``(oncoming torque, engine torque)`` [N m] in the speed phase (class docstring); arrays broadcast."""
        P = np.asarray(output_torque, dtype=float)
        rhs0 = np.asarray(input_acceleration, dtype=float) - self._b_out[0] * P
        rhs1 = np.asarray(output_acceleration, dtype=float) - self._b_out[1] * P
        Mi = self._Minv
        return Mi[0, 0] * rhs0 + Mi[0, 1] * rhs1, Mi[1, 0] * rhs0 + Mi[1, 1] * rhs1


def speed_phase_model(params=None, dt: float = 0.01, mimo: bool = False, actuator=None,
                      shift: SpeedPhaseShift | None = None, output_inertia: float = 0.0) -> LinearPredictionModel:
    """The MPC's prediction model of a shift's speed phase (3 -> 4 by default; cached per powertrain, dt, MVs).

    For any shift (``shift``, :meth:`SpeedPhaseShift.of` a plan) the mode locks the staying elements,
    the MV is the acting element's torque (the oncoming one in TSS, the offgoing one in STS) times
    the sign of its slip, and the other swapped element is a measured disturbance.  For the 3 -> 4:

    The gearbox alone (:func:`gearbox_models.seven_speed.seven_speed` with ``params``'
    ratios and member inertias) in the mode ``{"Cl2": "locked"}``, with the engine, pump and
    turbine inertia added to the input ring R3 (the lock-up clutch is closed), generated by
    :func:`codegen.make_functions` and discretised with a zero-order hold at ``dt`` by
    :meth:`~controllers.mpc.LinearPredictionModel.from_mode_functions` with MV ``tau_Cl1``
    (behind the actuator's lag and dead time), MDs ``tau_Cl3, tau_in, tau_out`` and outputs
    ``w_in`` (the input speed, tracked) and ``w_out`` (the output speed, measured only: without it
    the two integrating speeds and their disturbances are not detectable from ``w_in``).  States:
    the speed-phase mode's (``w_R3, w_C2`` for the thesis' 3 -> 4).

    The MPC then acts **around the feedforward** (the same one the PID has): the MV is the
    correction ``dtau_Cl1`` of the clutch request, and the capacity the feedforward request
    produces through the (linear) actuator enters as one more MD, ``ff(tau_Cl1)``, through
    the same plant column.  Move blocking then holds the *correction* over a block, not the
    request, so a few free moves follow a profile whose feedforward changes all the time.
    With ``mimo`` the engine torque's correction ``dtau_in`` is a second MV (the column of
    ``tau_in``, no actuator: the intervention acts at once); the MD ``tau_in`` is the
    feedforward engine torque (input torque less the PID's cut) in both cases.

    Parameters
    ----------
    params
        :class:`~gearbox_models.vehicle_parameters.PowertrainParameters` (default the
        default powertrain).
    dt
        Controller sample time [s].
    mimo
        Two MVs ``dtau_Cl1, dtau_in`` (else one, ``dtau_Cl1``).
    actuator
        The oncoming clutch's :class:`~gearbox_models.actuator.HydraulicActuator` (default
        the default actuator of the Cl1 pack).
    output_inertia
        Inertia added to the output member [kg m^2]: 0 (default) is the gearbox alone, the
        output torque a measured disturbance; :func:`vehicle_output_inertia` lumps the car
        with the output, and ``tau_out`` is then the road load at the output.  With the gearbox
        alone an element whose reaction goes to the output (a brake, say) moves the light
        output member rather than the input: its column of ``w_in`` can even have the sign
        opposite to the car's, in which the output is held by the vehicle.
    """
    from gearbox_models.actuator import DEFAULT_ACTUATOR
    from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN

    params = DEFAULT_POWERTRAIN if params is None else params
    shift = _default_shift(params) if shift is None else shift
    from .errors import check_finite

    J_out = check_finite("output_inertia [kg m^2] (0: the gearbox alone; vehicle_output_inertia(params): the car)",
                         output_inertia, non_negative=True)
    if actuator is None:
        return _speed_phase_model(params, float(dt), bool(mimo), params.gearbox.pack(shift.oncoming),
                                  DEFAULT_ACTUATOR, shift, J_out)
    return _speed_phase_model(params, float(dt), bool(mimo), actuator.clutch, actuator.parameters, shift, J_out)


@lru_cache(maxsize=32)
def _speed_phase_model(params, dt: float, mimo: bool, clutch, parameters, shift: SpeedPhaseShift,
                       output_inertia: float = 0.0):
    """:func:`speed_phase_model`, cached on what it depends on: the powertrain, ``dt``, ``mimo`` and the
    actuator's pack and parameters (a fresh actuator object per call used to miss the cache every time)."""
    from gearbox_models.actuator import HydraulicActuator

    actuator = HydraulicActuator(clutch=clutch, parameters=parameters)
    on, md = f"tau_{shift.mv}", model_disturbances(shift)
    base = LinearPredictionModel.from_mode_functions(
        _gearbox_functions(params, shift.staying, output_inertia), dt, mv=[on], md=list(md), outputs=list(OUTPUT_NAMES),
        actuators={on: actuator}, disturbance="auto")
    B_on = -base.B if shift.sign < 0 else base.B  # a capacity on a negative slip is a negative torque
    B_md = np.hstack([base.B_md, B_on])
    D_md = np.hstack([base.D_md, np.zeros((base.C.shape[0], 1))])
    B, mv, acts = B_on, (f"d{on}",), base.actuators
    if mimo:
        B = np.hstack([B, base.B_md[:, [md.index("tau_in")]]])
        mv, acts = (f"d{on}", "dtau_in"), (*acts, None)
    return LinearPredictionModel(A=base.A, B=B, B_md=B_md, C=base.C, D_md=D_md, dt=base.dt,
                                 state_names=base.state_names, mv_names=mv,
                                 md_names=(*base.md_names, f"ff({on})"), output_names=base.output_names,
                                 actuators=acts, disturbance="auto")


INPUT_RESPONSE_TIME = 0.3
"""How long [s] after a unit step of the acting clutch's capacity :func:`slows_input` reads the model's input speed
(past the actuator's dead time and lag, 40-60 ms, within a speed phase)."""


def slows_input(model: LinearPredictionModel) -> bool:
    r"""Whether the acting clutch's capacity (the model's first MV) slows the input speed ``w_in`` in ``model``.

    In a power-on upshift the oncoming clutch pulls the input down to the new gear's speed, so its column must
    lower :math:`\omega_{in}`: the response of ``w_in`` to a unit step of the MV, :data:`INPUT_RESPONSE_TIME` after
    it, is negative.  With the gearbox alone (:func:`speed_phase_model`'s ``output_inertia`` 0) an element whose
    reaction goes to the light output member can turn it the other way (the ZF 8HP's 2 -> 3: clutch C raises
    ``w_in`` by 0.15 rad/s per N m there, and lowers it by 0.65 with the car lumped on the output).
    """
    x = np.zeros(model.A.shape[0])
    u = np.zeros(model.B.shape[1])
    u[0] = 1.0
    for _ in range(max(1, round(INPUT_RESPONSE_TIME / model.dt))):
        x = model.A @ x + model.B @ u
    return float((model.C @ x)[list(model.output_names).index("w_in")]) < 0.0


def model_disturbances(shift: SpeedPhaseShift) -> tuple[str, str, str]:
    """Measured disturbances of :func:`speed_phase_model` before the feedforward capacity ``ff(tau_<acting>)``:
    the other swapped element's torque (the offgoing one in a TSS shift, the oncoming one in an STS
    shift), the engine torque and the output load."""
    return (f"tau_{shift.other}", "tau_in", "tau_out")
