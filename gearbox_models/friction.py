"""Friction laws of the wet clutches and brakes (thesis, section 3.2), symbolic and numeric.

Every law is a frozen dataclass with the method
``torque(slip, capacity, *, applied=None, backend=NUMPY)``:

* ``slip`` is the slip speed :math:`\\omega` [rad/s] of the shift element,
* ``capacity`` the *dynamic* capacity :math:`T_{fd} = \\mathrm{com}\\,T_{fmax,d}` [N m]
  (see :func:`dynamic_torque`),
* ``backend`` is :data:`NUMPY` (numbers / arrays in, numpy values out) or :data:`SYMPY`
  (symbols / expressions in, a sympy expression out).  The formula is written once against
  the small :class:`Backend` namespace, so both results are the same law.  The sympy
  expressions use only ``sign``, ``exp``, ``Abs``, ``Min``, ``Max`` and ``Piecewise``,
  which the CasADi translator of :mod:`codegen` supports.

The torque follows the sign convention of :mod:`gearbox_models.shift_elements`: a positive
torque opposes a positive slip, so every law is odd in the slip, :math:`T(-\\omega) = -T(\\omega)`.

Capacity
--------
:math:`T_{fmax} = N_f\\,F_{app}\\,\\mu\\,r_e` (:func:`friction_capacity`), with
:math:`r_e` from :func:`~gearbox_models.parameters.effective_radius`; the normalised
command :math:`\\mathrm{com}\\in[0, 1]` scales it: :math:`T_{fd} = \\mathrm{com}\\,T_{fmax,d}`,
:math:`T_{fs} = \\mathrm{com}\\,T_{fmax,s}` (:func:`dynamic_torque`, :func:`static_torque`).
Each law's :meth:`~FrictionLaw.static_capacity` gives :math:`T_{fs}` from :math:`T_{fd}`
through ``static_ratio`` :math:`= \\mu_s/\\mu_d`; it is what the simulator's lock /
break-loose test compares the reaction torque of a locked element with.

Sticking
--------
:class:`Coulomb`, :class:`CoulombViscous` and :class:`Stribeck` give the torque of a
*slipping* element.  At :math:`\\omega = 0` a Coulomb or Stribeck law returns 0
(:math:`\\mathrm{sgn}\\,0 = 0`): sticking is not part of these laws, it is handled by mode
switching in the simulator (the element becomes ``locked``, its torque a reaction of the
derived model, and it breaks loose when the reaction exceeds ``static_capacity``).
:class:`Karnopp` instead models sticking inside the law, with a stick band
:math:`|\\omega| < \\Delta\\omega` where the torque is the applied torque saturated at
:math:`\\pm T_s`.

In the hybrid plant (:class:`simulator.FrictionSpec.from_law`) every law locks and breaks
loose: the plant integrates :meth:`~FrictionLaw.slipping_torque` (Karnopp: its slip branch)
and locks an element when its slip falls to :attr:`~FrictionLaw.stick_band` (0 for Coulomb and
Stribeck; the viscous band edge :math:`\\omega_0/2`, whose slip would otherwise only decay
exponentially; Karnopp's :math:`\\Delta\\omega`, its stick band being the locked mode) with the
locked reaction within :meth:`~FrictionLaw.static_capacity`.

Defaults
--------
**[S]** public source, **[E]** engineering estimate (as in :mod:`gearbox_models.parameters`).

* ``static_ratio`` = ``mu_static / mu_dynamic`` of the default :class:`ClutchPack`
  (0.14 / 0.12 = 1.167). [S]/[E] wet (paper / oil) friction: :math:`\\mu_d` 0.10-0.13,
  :math:`\\mu_s/\\mu_d` 1.1-1.2.
* ``w_s`` = 2 rad/s. [E] Stribeck speed of a wet clutch: the boundary-lubrication drop
  from :math:`\\mu_s` to :math:`\\mu_d` happens within sliding speeds of about 0.1-0.3 m/s;
  at :math:`r_e \\approx 0.08` m, 0.16 m/s is 2 rad/s (19 rpm).
* ``delta`` = 2. [S] the Gaussian exponent usual for the Stribeck curve
  (Armstrong-Hélouvry); smooth in :math:`\\omega` (no kink of :math:`|\\omega|^\\delta`).
* ``K_v`` = 0.02 N m s/rad. [E] viscous (oil shear) slope, positive: a wet clutch needs a
  non-negative :math:`\\mu`-slip slope, a negative one excites shudder.  At zero command it
  is the drag of an open pack, 4 N m at 200 rad/s (about 1900 rpm), the few N m reported
  for open wet packs.  Above :math:`\\approx 3.5\\,\\omega_s` the Stribeck drop has decayed
  and the default curve rises monotonically even at full capacity.
* ``w0`` = 2 rad/s. [E] width of the viscous "saturation" law: full torque from
  :math:`|\\omega| = \\omega_0/2 = 1` rad/s (10 rpm), under 2 % of a typical shift slip
  (60-300 rad/s), so synchronisation times change by about 1 %; the slope
  :math:`2T_{fd}/\\omega_0` is stiff and meant for implicit / variable-step integrators.
* ``dw`` = 0.5 rad/s. [E] Karnopp stick band, about 5 rpm: under the 10-20 rpm slip
  threshold transmission controllers use to declare a clutch synchronised, and far below
  shift slip speeds.  The integrator step must keep the slip change per step within the
  band (or use zero-crossing detection) for the stick phase to be caught.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np
import sympy as sp

from .parameters import ClutchPack

__all__ = [
    "DEFAULT_STATIC_RATIO",
    "FRICTION_MODELS",
    "NUMPY",
    "SYMPY",
    "Backend",
    "Coulomb",
    "CoulombViscous",
    "FrictionLaw",
    "FrictionModelError",
    "FrictionParameterError",
    "Karnopp",
    "Stribeck",
    "dynamic_torque",
    "friction_capacity",
    "friction_model",
    "static_torque",
]


# ----------------------------------------------------------------------------- errors


class FrictionModelError(ValueError):
    """A friction model is unknown, misconfigured or called without an input it needs."""


class FrictionParameterError(FrictionModelError):
    """A friction-law parameter is missing, unknown or out of range.

    Attributes
    ----------
    law
        Registry name of the law (``"stribeck"`` ...).
    parameter
        The offending parameter name (or a comma-separated list).
    """

    def __init__(self, law: str, parameter: str, message: str):
        self.law = law
        self.parameter = parameter
        super().__init__(f"friction law {law!r}, parameter {parameter}: {message}")


# ----------------------------------------------------------------------------- backends


@dataclass(frozen=True)
class Backend:
    """The few functions a friction law needs, for one array / expression library.

    Attributes
    ----------
    name
        ``"numpy"`` or ``"sympy"``.
    sign, exp, abs
        Elementwise :math:`\\mathrm{sgn}` (0 at 0), exponential and absolute value.
    minimum, maximum
        Elementwise binary min / max.
    where
        ``where(condition, if_true, if_false)``.
    """

    name: str
    sign: Callable
    exp: Callable
    abs: Callable
    minimum: Callable
    maximum: Callable
    where: Callable

    def clip(self, x, lower, upper):
        """:math:`\\min(\\max(x, l), u)`."""
        return self.minimum(self.maximum(x, lower), upper)

    def finish(self, value):
        """Normalise a result: a float64 array or numpy scalar, or a sympy expression."""
        if self.name == "numpy":
            return np.asarray(value, dtype=float)[()]
        return sp.sympify(value)


def _sympy_where(condition, if_true, if_false):
    return sp.Piecewise((if_true, condition), (if_false, True))


NUMPY = Backend("numpy", np.sign, np.exp, np.abs, np.minimum, np.maximum, np.where)
"""Numeric backend: numbers and arrays (broadcasting), numpy results."""

SYMPY = Backend(
    "sympy", sp.sign, sp.exp, sp.Abs, lambda a, b: sp.Min(a, b), lambda a, b: sp.Max(a, b), _sympy_where
)
"""Symbolic backend: sympy expressions using only sign, exp, Abs, Min, Max, Piecewise."""

_BACKENDS = {"numpy": NUMPY, "sympy": SYMPY}


def _resolve_backend(backend: Backend | str) -> Backend:
    if isinstance(backend, Backend):
        return backend
    try:
        return _BACKENDS[backend]
    except (KeyError, TypeError):
        raise FrictionModelError(f"unknown backend {backend!r}; use NUMPY, SYMPY, 'numpy' or 'sympy'") from None


# ----------------------------------------------------------------------------- capacity


def friction_capacity(faces, apply_force, mu, r_effective):
    """Torque capacity of a multi-plate clutch, :math:`T_{fmax} = N_f F_{app} \\mu r_e` [N m].

    Numbers, arrays or sympy expressions are accepted (it is a product).

    Parameters
    ----------
    faces
        Number of friction faces :math:`N_f` [-].
    apply_force
        Clamping force :math:`F_{app}` [N] (piston pressure times area).
    mu
        Friction coefficient, dynamic or static [-].
    r_effective
        Effective radius :math:`r_e` [m] (:func:`~gearbox_models.parameters.effective_radius`).
    """
    return faces * apply_force * mu * r_effective


def _check_command(com) -> None:
    if isinstance(com, sp.Basic) and not com.is_number:
        return
    values = np.asarray(com, dtype=float)
    if not np.all((values >= 0.0) & (values <= 1.0)):
        raise FrictionModelError(f"the clutch command com must lie in [0, 1], found {com!r}")


def dynamic_torque(com, clutch: ClutchPack | None = None):
    """Dynamic (slipping) capacity :math:`T_{fd} = \\mathrm{com}\\,T_{fmax,d}` [N m].

    Parameters
    ----------
    com
        Normalised command in [0, 1] (number, array or sympy expression; numbers outside
        [0, 1] raise :class:`FrictionModelError`).
    clutch
        The pack; :math:`T_{fmax,d}` is :attr:`ClutchPack.max_dynamic_torque` (about 740 N m
        for the default pack).
    """
    _check_command(com)
    return com * (clutch or ClutchPack()).max_dynamic_torque


def static_torque(com, clutch: ClutchPack | None = None):
    """Static (break-loose) capacity :math:`T_{fs} = \\mathrm{com}\\,T_{fmax,s}` [N m]."""
    _check_command(com)
    return com * (clutch or ClutchPack()).max_static_torque


# ----------------------------------------------------------------------------- laws

_DEFAULT_PACK = ClutchPack()
DEFAULT_STATIC_RATIO = _DEFAULT_PACK.mu_static / _DEFAULT_PACK.mu_dynamic
"""Default :math:`\\mu_s/\\mu_d` of every law, that of the default pack (7/6 = 1.167)."""


def _check_positive(law: str, name: str, value, *, allow_zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise FrictionParameterError(law, name, f"must be a number, found {value!r}") from None
    ok = math.isfinite(x) and (x >= 0.0 if allow_zero else x > 0.0)
    if not ok:
        kind = "a finite non-negative number" if allow_zero else "a finite positive number"
        raise FrictionParameterError(law, name, f"must be {kind}, found {value!r}")
    return x


@dataclass(frozen=True, kw_only=True)
class FrictionLaw:
    """Base of the friction laws.

    Attributes
    ----------
    static_ratio
        :math:`\\mu_s/\\mu_d` [-], > 0; :meth:`static_capacity` is ``capacity * static_ratio``.

    Notes
    -----
    Class attributes:

    name
        Registry name.
    requires
        Names of the law's parameters (its dataclass fields).
    needs_applied
        Whether :meth:`torque` needs the ``applied`` torque (:class:`Karnopp`).
    """

    static_ratio: float = DEFAULT_STATIC_RATIO

    name: ClassVar[str] = "friction"
    requires: ClassVar[tuple[str, ...]] = ("static_ratio",)
    needs_applied: ClassVar[bool] = False
    _non_negative: ClassVar[frozenset[str]] = frozenset()

    def __post_init__(self):
        for f in fields(self):
            value = _check_positive(self.name, f.name, getattr(self, f.name), allow_zero=f.name in self._non_negative)
            object.__setattr__(self, f.name, value)

    def static_capacity(self, capacity):
        """Static capacity :math:`T_s = (\\mu_s/\\mu_d)\\,T_{fd}` [N m] from the dynamic one."""
        return capacity * self.static_ratio

    def for_clutch(self, clutch: ClutchPack):
        """A copy whose ``static_ratio`` is ``clutch.mu_static / clutch.mu_dynamic``."""
        return replace(self, static_ratio=clutch.mu_static / clutch.mu_dynamic)

    def parameters(self) -> dict[str, float]:
        """``{name: value}`` of the law's parameters."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def torque(self, slip, capacity, *, applied=None, backend: Backend | str = NUMPY):
        """Friction torque [N m] opposing the slip ``slip`` [rad/s] at dynamic capacity ``capacity`` [N m].

        Parameters
        ----------
        slip
            Slip speed :math:`\\omega` [rad/s].
        capacity
            Dynamic capacity :math:`T_{fd}` [N m], >= 0.
        applied
            Torque [N m] the element must transmit to stay stuck (same sign convention as
            the result); only used by :class:`Karnopp`, ignored by the other laws.
        backend
            :data:`NUMPY` or :data:`SYMPY` (or their names).

        Returns
        -------
        numpy value (array or scalar) or sympy expression.
        """
        be = _resolve_backend(backend)
        if be is NUMPY:
            slip, capacity = np.asarray(slip, dtype=float), np.asarray(capacity, dtype=float)
            applied = None if applied is None else np.asarray(applied, dtype=float)
        return be.finish(self._torque(slip, capacity, applied, be))

    def _torque(self, slip, capacity, applied, be: Backend):  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def stick_band(self) -> float:
        """Slip speed [rad/s] below which a hybrid plant treats the element as stuck if it can hold.

        0 for laws that reach zero slip in finite time (:class:`Coulomb`, :class:`Stribeck`):
        the plant locks them at zero slip.  See :class:`CoulombViscous` and :class:`Karnopp`.
        """
        return 0.0

    def slipping_torque(self, slip, capacity, *, backend: Backend | str = NUMPY):
        """Torque [N m] of the element while it slips, the law a hybrid plant integrates.

        Sticking is the plant's ``locked`` mode (lock-up at :attr:`stick_band`, break-loose
        beyond :meth:`static_capacity`), so no applied torque is needed; for every law but
        :class:`Karnopp` this is :meth:`torque`.
        """
        return self.torque(slip, capacity, backend=backend)


@dataclass(frozen=True, kw_only=True)
class Coulomb(FrictionLaw):
    """Coulomb friction, :math:`T = T_{fd}\\,\\mathrm{sgn}(\\omega)`.

    Valid while slipping (:math:`\\omega \\ne 0`); at :math:`\\omega = 0` it returns 0 and
    the stick phase is the simulator's ``locked`` mode.
    """

    name: ClassVar[str] = "coulomb"
    requires: ClassVar[tuple[str, ...]] = ("static_ratio",)

    def _torque(self, slip, capacity, applied, be):
        return capacity * be.sign(slip)


@dataclass(frozen=True, kw_only=True)
class CoulombViscous(FrictionLaw):
    """Coulomb friction with a viscous band ("saturation" law), continuous at zero slip.

    .. math::
        T = T_{fd}\\,\\min(2\\omega/\\omega_0, 1) \\; (\\omega \\ge 0), \\qquad
        T = T_{fd}\\,\\max(2\\omega/\\omega_0, -1) \\; (\\omega < 0),

    i.e. :math:`T = T_{fd}\\,\\mathrm{clip}(2\\omega/\\omega_0, -1, 1)`: linear (viscous) for
    :math:`|\\omega| < \\omega_0/2`, Coulomb beyond.

    Attributes
    ----------
    w0
        Band width :math:`\\omega_0` [rad/s], > 0 (default 2 rad/s, see the module notes).
    """

    w0: float = 2.0

    name: ClassVar[str] = "viscous"
    requires: ClassVar[tuple[str, ...]] = ("static_ratio", "w0")

    def _torque(self, slip, capacity, applied, be):
        return capacity * be.clip(2 * slip / self.w0, -1, 1)

    @property
    def stick_band(self) -> float:
        """:math:`\\omega_0/2` [rad/s], the edge of the viscous band.

        Inside the band the slip only decays exponentially, it never reaches zero: a hybrid
        plant locks the element when its slip falls to the band edge and the locked reaction is
        within the static capacity (the band's remaining slip energy, :math:`\\tfrac12 J_{eff}
        (\\omega_0/2)^2`, is dissipated by the lock-up).
        """
        return 0.5 * self.w0


def _stribeck_magnitude(speed, capacity, law, be: Backend):
    """:math:`T_c + (T_s - T_c)\\,e^{-(s/\\omega_s)^\\delta}` [N m] for a speed argument :math:`s \\ge 0`."""
    t_c = capacity
    t_s = law.static_capacity(capacity)
    return t_c + (t_s - t_c) * be.exp(-((speed / law.w_s) ** law.delta))


@dataclass(frozen=True, kw_only=True)
class Stribeck(FrictionLaw):
    """Static + Coulomb + viscous friction with the Stribeck effect.

    .. math::
        T(\\omega) = \\left[T_c + (T_s - T_c)\\,e^{-|\\omega/\\omega_s|^\\delta}
        + K_v |\\omega|\\right] \\mathrm{sgn}(\\omega),

    with :math:`T_c = T_{fd}` (``capacity``) and :math:`T_s` = :meth:`static_capacity`.
    It jumps at :math:`\\omega = 0` (from :math:`-T_s` to :math:`T_s`) by design; the stick
    phase is the simulator's ``locked`` mode.

    Attributes
    ----------
    w_s
        Stribeck speed :math:`\\omega_s` [rad/s], > 0 (default 2).
    delta
        Stribeck exponent :math:`\\delta` [-], > 0 (default 2).
    K_v
        Viscous coefficient :math:`K_v` [N m s/rad], >= 0 (default 0.02).
    static_ratio
        :math:`T_s/T_c = \\mu_s/\\mu_d` (default 7/6).
    """

    w_s: float = 2.0
    delta: float = 2.0
    K_v: float = 0.02

    name: ClassVar[str] = "stribeck"
    requires: ClassVar[tuple[str, ...]] = ("static_ratio", "w_s", "delta", "K_v")
    _non_negative: ClassVar[frozenset[str]] = frozenset({"K_v"})

    def _torque(self, slip, capacity, applied, be):
        speed = be.abs(slip)
        return (_stribeck_magnitude(speed, capacity, self, be) + self.K_v * speed) * be.sign(slip)


@dataclass(frozen=True, kw_only=True)
class Karnopp(FrictionLaw):
    """Karnopp's stick-slip law: a Stribeck slip branch outside a stick band.

    .. math::
        T = \\left[T_c + (T_s - T_c)\\,e^{-((|\\omega| - \\Delta\\omega)/\\omega_s)^\\delta}
        + K_v|\\omega|\\right]\\mathrm{sgn}(\\omega) \\quad (|\\omega| \\ge \\Delta\\omega),
        \\qquad
        T = \\mathrm{sat}(T_{applied}, \\pm T_s) \\quad (|\\omega| < \\Delta\\omega).

    In the stick band the element transmits the torque it is asked for (``applied``, the
    torque that keeps the slip from changing) up to the static capacity.  The exponent's
    base is clamped at 0 (``max(|w| - dw, 0)``) so the unused branch stays finite.

    Attributes
    ----------
    dw
        Half-width :math:`\\Delta\\omega` of the stick band [rad/s], > 0 (default 0.5).
    w_s, delta, K_v
        As for :class:`Stribeck`.
    """

    dw: float = 0.5
    w_s: float = 2.0
    delta: float = 2.0
    K_v: float = 0.02

    name: ClassVar[str] = "karnopp"
    requires: ClassVar[tuple[str, ...]] = ("static_ratio", "dw", "w_s", "delta", "K_v")
    needs_applied: ClassVar[bool] = True
    _non_negative: ClassVar[frozenset[str]] = frozenset({"K_v"})

    def _torque(self, slip, capacity, applied, be):
        if applied is None:
            raise FrictionModelError(
                "friction law 'karnopp' needs the applied torque: call torque(slip, capacity, applied=...)"
            )
        speed = be.abs(slip)
        slipping = self._slip_branch(slip, capacity, be)
        t_s = self.static_capacity(capacity)
        sticking = be.clip(applied, -t_s, t_s)
        return be.where(speed < self.dw, sticking, slipping)

    @property
    def stick_band(self) -> float:
        """:math:`\\Delta\\omega` [rad/s]: the stick band is the hybrid plant's locked mode."""
        return self.dw

    def slipping_torque(self, slip, capacity, *, backend: Backend | str = NUMPY):
        """The slip branch [N m], :math:`[T_c + (T_s - T_c)e^{-(\\max(|\\omega| - \\Delta\\omega, 0)/\\omega_s)^\\delta}
        + K_v|\\omega|]\\,\\mathrm{sgn}(\\omega)`, for every slip.

        Inside the band it is :math:`(T_s + K_v|\\omega|)\\,\\mathrm{sgn}\\,\\omega`, the
        saturated value of the stick branch: what the element carries when it cannot stick
        (a hybrid plant locks it in the band when the locked reaction is within :math:`T_s`).
        """
        be = _resolve_backend(backend)
        if be is NUMPY:
            slip, capacity = np.asarray(slip, dtype=float), np.asarray(capacity, dtype=float)
        return be.finish(self._slip_branch(slip, capacity, be))

    def _slip_branch(self, slip, capacity, be: Backend):
        speed = be.abs(slip)
        excess = be.maximum(speed - self.dw, 0)
        return (_stribeck_magnitude(excess, capacity, self, be) + self.K_v * speed) * be.sign(slip)


# ----------------------------------------------------------------------------- registry

FRICTION_MODELS: Mapping[str, type[FrictionLaw]] = {
    "coulomb": Coulomb,
    "viscous": CoulombViscous,
    "stribeck": Stribeck,
    "karnopp": Karnopp,
}
"""Registry name -> friction-law class."""


def friction_model(name: str, *, use_defaults: bool = True, **params: Any) -> FrictionLaw:
    """Build the friction law registered as ``name`` from keyword parameters.

    Parameters
    ----------
    name
        One of :data:`FRICTION_MODELS` (``coulomb``, ``viscous``, ``stribeck``, ``karnopp``).
    use_defaults
        If false, every parameter in the law's ``requires`` must be given (for scenario
        files that must state their friction data); a parameter given as ``None`` is
        always missing.
    **params
        The law's parameters.

    Raises
    ------
    FrictionModelError
        Unknown name (the message lists the known ones).
    FrictionParameterError
        Unknown, missing or out-of-range parameters (the message lists the allowed ones).
    """
    try:
        cls = FRICTION_MODELS[name]
    except (KeyError, TypeError):
        raise FrictionModelError(
            f"unknown friction model {name!r}; known models: {', '.join(FRICTION_MODELS)}"
        ) from None
    allowed = ", ".join(cls.requires)
    unknown = sorted(set(params) - set(cls.requires))
    if unknown:
        raise FrictionParameterError(name, ", ".join(unknown), f"unknown; the parameters of {name!r} are: {allowed}")
    given = {k: v for k, v in params.items() if v is not None}
    missing = [p for p in cls.requires if p not in given and (p in params or not use_defaults)]
    if missing:
        raise FrictionParameterError(name, ", ".join(missing), f"missing; the parameters of {name!r} are: {allowed}")
    return cls(**given)
