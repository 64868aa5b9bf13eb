"""The settings of an MPC speed-phase law (horizons, weights, noise), checked on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.mpc import MPCSettings

from .errors import ShiftControlError
from .errors import check_finite as _check
from .prediction import OUTPUT_NAMES

__all__ = ["MPCTuning"]


@dataclass(frozen=True)
class MPCTuning:
    """Weights, horizons and observer noise of :class:`~shift_control.speed_laws.MPCSpeedLaw`.

    Scaled, dimensionless weights.

    Attributes
    ----------
    Np, Nc
        Prediction horizon and number of free moves [samples].
    q
        Weight of the input-speed tracking error, scaled by ``y_scale`` [rad/s].
    q_output
        MIMO only: weight of the output-speed error against the output speed expected along
        the planned output torque (0: the output speed is measured only).  With the output
        torque a measured disturbance, what the MPC can still change of the output speed is
        the reaction of the gearbox members it decelerates: this weight makes the clutch
        carry that reaction instead of passing it to the drivetrain.
    r_clutch, r_engine
        Weights of the clutch request's deviation from its feedforward target and (MIMO)
        of the engine torque's deviation from the feedforward engine torque, scaled by
        ``u_scale`` [N m].
    r_du_clutch, r_du_engine
        Move suppression of the clutch request and (MIMO) of the engine torque.
    y_scale, u_scale
        [rad/s], [N m].
    du_max_clutch, du_max_engine
        Largest move per sample [N m] (the clutch's keeps the actuator off its rate limit).
    disturbance_noise, process_noise, measurement_noise
        Kalman filter variances per sample (:class:`~controllers.mpc.DisturbanceObserver`).
    clutch_target
        MIMO only: the clutch feedforward as a fraction of the PID's (1: the same split of the
        inertia torque; below 1 the engine is cut further by the difference, within
        :math:`c_{max}`, so that the profile's deceleration is kept: less clutch heat, a
        lower output torque in the speed phase).
    feedforward
        Act around the clutch feedforward (default).  False: the clutch MV is the request
        itself, with the weight ``r_clutch`` towards zero (the thesis' formulation, for
        experiment 1); the engine cut stays the PID's.
    geometric_blocks
        Move blocks from :attr:`blocks` (default); False: the settings' default, moves in
        the first ``Nc - 1`` samples and the last held to the end (MATLAB's, the thesis').
    landing_exponent
        SISO law (``mpc``) in a power-off downshift only: land on the phase's synchronisation
        band at the feasible duration with the front-loaded profile of this exponent
        :math:`\\ge 2` (:func:`~shift_control.landing.band_landing`); 0 (default): the quintic to
        :math:`-s_l`, which enters the band at about 0.82 of the duration.  The MIMO law takes
        its planned trajectory's exponent instead (``trajectory_exponent``).
    """

    Np: int = 30
    Nc: int = 4
    q: float = 1.0
    q_output: float = 0.0
    r_clutch: float = 0.05
    r_engine: float = 0.05
    r_du_clutch: float = 0.2
    r_du_engine: float = 0.2
    y_scale: float = 1.0
    u_scale: float = 10.0
    du_max_clutch: float = 60.0
    du_max_engine: float = 100.0
    disturbance_noise: float = 1e-1
    process_noise: float = 1e-2
    measurement_noise: float = 1e-2
    clutch_target: float = 1.0
    feedforward: bool = True
    geometric_blocks: bool = True
    landing_exponent: float = 0.0

    def __post_init__(self):
        for name in ("Np", "Nc"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ShiftControlError(f"MPC tuning {name} must be a positive integer, found {v!r}")
        if self.Nc > self.Np:
            raise ShiftControlError(f"MPC tuning Nc = {self.Nc} exceeds Np = {self.Np}")
        for name in ("q", "q_output", "r_clutch", "r_engine", "r_du_clutch", "r_du_engine", "process_noise"):
            _check(f"MPC tuning {name}", getattr(self, name), non_negative=True)
        for name in ("y_scale", "u_scale", "du_max_clutch", "du_max_engine", "disturbance_noise",
                     "measurement_noise", "clutch_target"):
            _check(f"MPC tuning {name}", getattr(self, name), positive=True)
        le = _check("MPC tuning landing_exponent", self.landing_exponent, non_negative=True)
        if 0 < le < 2:
            raise ShiftControlError(f"MPC tuning landing_exponent must be 0 (the quintic) or >= 2 (a band landing), "
                                    f"found {self.landing_exponent!r}")
        for name in ("feedforward", "geometric_blocks"):
            if not isinstance(getattr(self, name), bool):
                raise ShiftControlError(f"MPC tuning {name} must be True or False, found {getattr(self, name)!r}")

    def settings(self, mimo: bool, clutch_mv: str = "dtau_Cl1") -> MPCSettings:
        """The :class:`~controllers.mpc.MPCSettings` of :func:`~shift_control.prediction.speed_phase_model`.

        The MVs are corrections.

        The MV targets are 0 (the feedforward itself); the MV bounds are set per sample by
        :class:`~shift_control.speed_laws.MPCSpeedLaw` (the correction keeps the request within ``[0, T_max]`` and
        the engine torque within ``[(1 - c_max) T_in, T_in]``).  ``clutch_mv`` names the
        clutch's MV (``dtau_<oncoming>``, :func:`~shift_control.prediction.speed_phase_model`).
        """
        blocks = self.blocks if self.geometric_blocks else None
        w_in, w_out = OUTPUT_NAMES
        if mimo:
            return MPCSettings(
                Np=self.Np, Nc=self.Nc, blocks=blocks, q={w_in: self.q, w_out: self.q_output},
                y_scale=self.y_scale, r={clutch_mv: self.r_clutch, "dtau_in": self.r_engine},
                r_du={clutch_mv: self.r_du_clutch, "dtau_in": self.r_du_engine}, u_scale=self.u_scale,
                du_max={clutch_mv: self.du_max_clutch, "dtau_in": self.du_max_engine})
        return MPCSettings(
            Np=self.Np, Nc=self.Nc, blocks=blocks, q={w_in: self.q}, y_scale=self.y_scale,
            r=self.r_clutch, r_du=self.r_du_clutch, u_scale=self.u_scale, du_max=self.du_max_clutch)

    @property
    def blocks(self) -> tuple[int, ...] | None:
        """Move blocks: a first block of one sample, the other ``Nc - 1`` growing 1 : 2 : 4 .. over the rest.

        ``None`` (the settings' default) when ``Nc = 1`` or when there is no room to grow.
        """
        n, rest = self.Nc, self.Np - 1
        if n == 1 or rest < 2 * (n - 1):
            return None
        raw = [2.0**i for i in range(n - 1)]
        sizes = [max(1, math.floor(r * rest / sum(raw))) for r in raw]
        sizes[-1] += rest - sum(sizes)
        return (1, *sizes)
