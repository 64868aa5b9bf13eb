"""Fit of the planetary ratios (and of integer tooth counts) to quoted overall ratios.

The overall ratio of each gear is derived symbolically from the bond graph
(:func:`gearbox_models.shift_table.analyse_gear`); the fit minimises the squared log
errors :math:`\\sum_g \\ln^2(i_g(h) / i_g^{quoted})` over the chosen gears, so that a 1 %
error weighs the same in first gear as in seventh.  The result reports the residual of
every gear, fitted or not.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.optimize import least_squares

from .quoted import QUOTED_RATIOS
from .seven_speed import RATIO_SYMBOLS
from .shift_table import GEARS, analyse_gear

__all__ = ["RatioFit", "ToothCounts", "derived_ratio_functions", "fit_ratios", "fit_tooth_counts"]

DEFAULT_FIT_GEARS = ("1", "2", "3", "4", "5", "7")
"""Gears the default fit uses: the ones the kinematics can meet together (digest section 1)."""


@dataclass(frozen=True)
class RatioFit:
    """Result of :func:`fit_ratios`.

    Attributes
    ----------
    h
        Fitted ``(h1, h2, h3)``.
    fitted_gears
        Gears included in the objective.
    derived, quoted
        Gear -> ratio from the model at ``h`` / quoted.
    residuals
        Gear -> relative error ``derived / quoted - 1`` (every gear, fitted or not).
    """

    h: tuple[float, float, float]
    fitted_gears: tuple[str, ...]
    derived: Mapping[str, float]
    quoted: Mapping[str, float]
    residuals: Mapping[str, float]

    @property
    def max_fitted_residual(self) -> float:
        """Largest relative error among the fitted gears."""
        return max(abs(self.residuals[g]) for g in self.fitted_gears)

    def table(self) -> str:
        """Plain-text table: gear, quoted, derived, residual, fitted or not."""
        lines = ["gear  quoted  derived  residual  in fit"]
        for g in self.quoted:
            mark = "yes" if g in self.fitted_gears else "no"
            lines.append(
                f"{g:>4}  {self.quoted[g]:6.3f}  {self.derived[g]:7.3f}  {100 * self.residuals[g]:+7.2f} %  {mark}"
            )
        return "\n".join(lines)


_RATIO_CACHE: dict = {}


def derived_ratio_functions() -> dict[str, callable]:
    """Gear -> numeric function ``ratio(h1, h2, h3)`` lambdified from the derived expressions."""
    if not _RATIO_CACHE:
        for g in GEARS:
            expr = analyse_gear(g).ratio
            _RATIO_CACHE[g] = (expr, sp.lambdify(RATIO_SYMBOLS, expr, "math"))
    return {g: f for g, (_, f) in _RATIO_CACHE.items()}


def fit_ratios(
    quoted: Mapping[str, float] = QUOTED_RATIOS,
    gears: Iterable[str] = DEFAULT_FIT_GEARS,
    start: tuple[float, float, float] = (1.0, 2.5, 1.5),
) -> RatioFit:
    """Least-squares ``(h1, h2, h3)`` for the quoted ratios of ``gears``.

    Raises
    ------
    ValueError
        For a gear without a quoted ratio, or fewer than three gears (three unknowns).
    """
    gears = tuple(gears)
    missing = [g for g in gears if g not in quoted]
    if missing:
        raise ValueError(f"no quoted ratio for gear(s) {missing}; quoted gears are {list(quoted)}")
    if len(gears) < 3:
        raise ValueError(f"fitting three ratios h1, h2, h3 needs at least three gears, got {list(gears)}")
    funcs = derived_ratio_functions()

    def residual(h):
        return [np.log(funcs[g](*h) / quoted[g]) for g in gears]

    sol = least_squares(residual, start, bounds=([0.2, 1.0, 0.2], [5.0, 6.0, 5.0]), xtol=1e-14, ftol=1e-14)
    h = tuple(float(v) for v in sol.x)
    return _report(h, gears, quoted)


def _report(h, gears, quoted) -> RatioFit:
    funcs = derived_ratio_functions()
    derived = {g: float(funcs[g](*h)) for g in quoted}
    residuals = {g: derived[g] / quoted[g] - 1 for g in quoted}
    return RatioFit(h, tuple(gears), derived, dict(quoted), residuals)


@dataclass(frozen=True)
class ToothCounts:
    """Integer tooth counts of both sets and the fit they give.

    ``h1 = zs1/zs2``, ``h2 = zr/zs2``, ``h3 = zr3/zs3``.
    """

    zs1: int
    zs2: int
    zr: int
    zs3: int
    zr3: int
    fit: RatioFit

    @property
    def h(self) -> tuple[float, float, float]:
        """The ratios the tooth counts give."""
        return (self.zs1 / self.zs2, self.zr / self.zs2, self.zr3 / self.zs3)


def fit_tooth_counts(
    ratio_fit: RatioFit | None = None,
    sun_range: range = range(20, 91),
    planets: int = 3,
    min_planet_teeth: int = 12,
) -> ToothCounts:
    """Integer tooth counts near a ratio fit that can be assembled, minimising the same objective.

    Assembly conditions: the planet of the simple set has ``(zr3 - zs3)/2`` teeth and the
    long pinion of the Ravigneaux set ``(zr - zs1)/2`` (both integers), and for equally
    spaced planets ``(zs + zr)`` is divisible by their number (``planets``); planets have
    at least ``min_planet_teeth`` teeth.
    """
    ratio_fit = ratio_fit or fit_ratios()
    h1, h2, h3 = ratio_fit.h
    gears, quoted = ratio_fit.fitted_gears, ratio_fit.quoted
    funcs = derived_ratio_functions()
    best = None
    for zs2 in sun_range:
        for zs1, zr in itertools.product(_near(h1 * zs2), _near(h2 * zs2)):
            if (zr - zs1) % 2 or (zr + zs1) % planets or (zr - zs1) // 2 < min_planet_teeth:
                continue
            for zs3 in sun_range:
                for zr3 in _near(h3 * zs3):
                    if (zr3 - zs3) % 2 or (zr3 + zs3) % planets or (zr3 - zs3) // 2 < min_planet_teeth:
                        continue
                    h = (zs1 / zs2, zr / zs2, zr3 / zs3)
                    cost = sum(np.log(funcs[g](*h) / quoted[g]) ** 2 for g in gears)
                    if best is None or cost < best[0]:
                        best = (cost, zs1, zs2, zr, zs3, zr3)
    _, zs1, zs2, zr, zs3, zr3 = best
    h = (zs1 / zs2, zr / zs2, zr3 / zs3)
    return ToothCounts(zs1, zs2, zr, zs3, zr3, _report(h, gears, quoted))


def _near(x: float) -> range:
    return range(max(1, int(np.floor(x)) - 1), int(np.ceil(x)) + 2)
