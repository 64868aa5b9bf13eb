"""Default physical parameters of the gearbox, each with where it comes from.

The thesis gives no numeric inertias, clutch data or vehicle data.  Values are marked
**[S]** from a public source, **[E]** an engineering estimate, **[D]** derived from the
kinematics.  All objects are frozen; :meth:`GearboxParameters.substitutions` gives the
``{symbol: value}`` map for the symbolic models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import sympy as sp

__all__ = ["DEFAULT_CLUTCHES", "DEFAULT_GEARBOX", "ClutchPack", "GearboxParameters", "effective_radius"]


def effective_radius(r_outer: float, r_inner: float) -> float:
    """Effective friction radius of an annular face, uniform pressure [m].

    :math:`r_e = \\tfrac{2}{3}\\,(R_o^3 - R_i^3)/(R_o^2 - R_i^2)`.
    """
    if not r_outer > r_inner > 0:
        raise ValueError(f"clutch radii must satisfy r_outer > r_inner > 0, found {r_outer} and {r_inner}")
    return 2.0 / 3.0 * (r_outer**3 - r_inner**3) / (r_outer**2 - r_inner**2)


@dataclass(frozen=True)
class ClutchPack:
    """A wet multi-plate clutch or brake.

    Attributes
    ----------
    faces
        Number of friction faces :math:`N_f` [-].
    r_outer, r_inner
        Friction-face radii [m].
    piston_area
        Piston area [m^2].
    p_max
        Maximum apply pressure [Pa].
    mu_dynamic, mu_static
        Friction coefficients while slipping / sticking [-].
    """

    faces: int = 6  # [E] 3 plates, both sides
    r_outer: float = 0.090  # [E] m
    r_inner: float = 0.070  # [E] m
    piston_area: float = 8e-3  # [E] m^2
    p_max: float = 1.6e6  # [E] Pa
    mu_dynamic: float = 0.12  # [S]/[E] wet friction 0.10-0.13
    mu_static: float = 0.14  # [S]/[E] mu_s/mu_d 1.1-1.2

    @property
    def r_effective(self) -> float:
        """Effective radius [m]."""
        return effective_radius(self.r_outer, self.r_inner)

    def capacity(self, apply_force: float, static: bool = False) -> float:
        """:math:`T = N_f F \\mu r_e` [N m] at apply force ``apply_force`` [N]."""
        mu = self.mu_static if static else self.mu_dynamic
        return self.faces * apply_force * mu * self.r_effective

    @property
    def max_dynamic_torque(self) -> float:
        """Capacity while slipping at full pressure [N m] (about 740 N m by default)."""
        return self.capacity(self.piston_area * self.p_max)

    @property
    def max_static_torque(self) -> float:
        """Capacity while locked at full pressure [N m]."""
        return self.capacity(self.piston_area * self.p_max, static=True)


@dataclass(frozen=True)
class GearboxParameters:
    """Ratios and member inertias of the 7-speed gearbox.

    Attributes
    ----------
    h1, h2, h3
        Planetary ratios [-].  [D] least-squares fit of gears 1-5 and 7 of the thesis'
        quoted ratio table (reproduced by :func:`gearbox_models.fit.fit_ratios`, checked in
        the tests); 6th and reverse then follow from the kinematics.
    I_R3, I_C3, I_C2, I_S2, I_S1, I_R2
        Member inertias [kg m^2]. [E] Ring gear of 85 teeth, module 1.75, 25 mm face is
        about 0.007 kg m^2; clutch drums dominate the members they carry.
    """

    h1: float = 0.9413
    h2: float = 2.5700
    h3: float = 1.4074
    I_R3: float = 0.010  # [E] input ring with C1 drum
    I_C3: float = 0.010  # [E] carrier 3 with C2/C3 drums
    I_C2: float = 0.020  # [E] Ravigneaux carrier with drum
    I_S2: float = 0.008  # [E]
    I_S1: float = 0.005  # [E]
    I_R2: float = 0.015  # [E] output ring
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        for f in fields(self):
            if f.name == "extra":
                continue
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"gearbox parameter {f.name} must be a positive number, found {v!r}")

    def substitutions(self) -> dict[sp.Symbol, float]:
        """``{symbol: value}`` for the symbolic gearbox (ratios are positive symbols)."""
        out: dict[sp.Symbol, float] = {}
        for f in fields(self):
            if f.name == "extra":
                continue
            sym = sp.Symbol(f.name, positive=True) if f.name.startswith("h") else sp.Symbol(f.name)
            out[sym] = float(getattr(self, f.name))
        return out


DEFAULT_GEARBOX = GearboxParameters()
"""The default gearbox parameters."""

DEFAULT_CLUTCHES: dict[str, ClutchPack] = {
    "Cl1": ClutchPack(),
    "Cl2": ClutchPack(),
    "Cl3": ClutchPack(),
    "Cl4": ClutchPack(),
    "Br1": ClutchPack(faces=8),  # [E] brakes carry reaction torque of the low gears
    "Br2": ClutchPack(faces=8),
}
"""Clutch packs of every shift element ([E]: same pack for C1..C4, more faces for the brakes)."""
