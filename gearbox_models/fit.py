"""Fit of the planetary ratios (and of integer tooth counts) to quoted overall ratios.

The overall ratio of each gear follows from the gearbox's topology (any gearbox); the fit minimises the
squared log
errors :math:`\\sum_g \\ln^2(i_g(h) / i_g^{quoted})` over the chosen gears, so that a 1 %
error weighs the same in first gear as in seventh.  The result reports the residual of
every gear, fitted or not.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp
from scipy.optimize import least_squares

from .gearbox import Gearbox, GearSet
from .kinematics import kinematic_ratio_function
from .modes import default_gearbox
from .quoted import QUOTED_RATIOS

__all__ = ["RatioFit", "ToothCounts", "derived_ratio_functions", "fit_ratios", "fit_tooth_counts", "ratio_symbols"]

DEFAULT_FIT_GEARS = ("1", "2", "3", "4", "5", "7")
"""Gears the default fit of the thesis' gearbox uses: the ones its kinematics can meet together (digest section 1)."""

_BOUNDS = {"h": (1.05, 6.0), "h1": (0.2, 5.0), "h2": (1.0, 6.0)}
"""Search range of each kind of ratio (a ring has more teeth than its sun)."""


def ratio_symbols(gearbox: Gearbox) -> tuple[sp.Symbol, ...]:
    """The gearbox's ratio symbols, sorted by name (the order of :attr:`RatioFit.h`)."""
    return tuple(sorted((sym for s in gearbox.sets for sym in s.ratio_symbols), key=str))


@dataclass(frozen=True)
class RatioFit:
    """Result of :func:`fit_ratios`.

    Attributes
    ----------
    h
        Fitted ratios in the order of :func:`ratio_symbols` (``(h1, h2, h3)`` for the thesis').
    fitted_gears
        Gears included in the objective.
    derived, quoted
        Gear -> ratio from the model at ``h`` / quoted.
    residuals
        Gear -> relative error ``derived / quoted - 1`` (every gear, fitted or not).
    symbols
        The ratio symbols, in the order of ``h``.
    """

    h: tuple[float, ...]
    fitted_gears: tuple[str, ...]
    derived: Mapping[str, float]
    quoted: Mapping[str, float]
    residuals: Mapping[str, float]
    symbols: tuple[sp.Symbol, ...] = ()

    @property
    def values(self) -> dict[str, float]:
        """Ratio symbol name -> fitted value."""
        return {str(k): v for k, v in zip(self.symbols, self.h, strict=True)}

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


def derived_ratio_functions(gearbox: Gearbox | None = None) -> dict[str, Callable[..., float]]:
    """Gear -> numeric function ``ratio(*h)`` (``h`` in :func:`ratio_symbols` order).

    From the speed constraints of the topology
    (:func:`~gearbox_models.kinematics.kinematic_ratio_function`), which the tests check
    against the ratios derived from the bond graph for every gear of both library gearboxes;
    they cost microseconds per call where a symbolic derivation of a four-set gearbox takes
    seconds.
    """
    gb = (gearbox or default_gearbox()).symbolic()
    return dict(_ratio_functions(gb))


@lru_cache(maxsize=8)
def _ratio_functions(gb: Gearbox) -> tuple[tuple[str, Callable[..., float]], ...]:
    syms = ratio_symbols(gb)
    return tuple((g, kinematic_ratio_function(gb, els, syms)) for g, els in gb.table.items())


def _bounds(gb: Gearbox) -> tuple[list[float], list[float]]:
    by_symbol = {sym: _BOUNDS[name] for s in gb.sets
                 for name, sym in zip(_ratio_names(s), s.ratio_symbols, strict=True)}
    lo, hi = zip(*(by_symbol[sym] for sym in ratio_symbols(gb)), strict=True)
    return list(lo), list(hi)


def _ratio_names(s: GearSet) -> tuple[str, ...]:
    from .gearbox import SET_KINDS

    return SET_KINDS[s.kind]["ratios"]


def fit_ratios(
    quoted: Mapping[str, float] = QUOTED_RATIOS,
    gears: Iterable[str] = DEFAULT_FIT_GEARS,
    start: Iterable[float] | None = None,
    gearbox: Gearbox | None = None,
) -> RatioFit:
    """Least-squares ratios of ``gearbox``'s sets for the quoted ratios of ``gears``.

    Minimises :math:`\\sum_g \\ln^2(i_g(h) / i_g^{quoted})` over the gears given (default: the
    thesis' gearbox and quoted table).

    Raises
    ------
    ValueError
        For a gear without a quoted ratio, or fewer gears than ratios to fit.
    """
    gb = gearbox or default_gearbox()
    gears = tuple(gears)
    n = len(ratio_symbols(gb))
    missing = [g for g in gears if g not in quoted]
    if missing:
        raise ValueError(f"no quoted ratio for gear(s) {missing}; quoted gears are {list(quoted)}")
    if len(gears) < n:
        raise ValueError(f"fitting {n} ratios needs at least {n} gears, got {list(gears)}")
    funcs = derived_ratio_functions(gb)
    lo, hi = _bounds(gb)
    x0 = list(start) if start is not None else [float(np.sqrt(a * b)) for a, b in zip(lo, hi, strict=True)]

    def residual(h):
        return [np.log(funcs[g](*h) / quoted[g]) for g in gears]

    sol = least_squares(residual, x0, bounds=(lo, hi), xtol=1e-14, ftol=1e-14)
    return _report(gb, tuple(float(v) for v in sol.x), gears, quoted)


def _report(gb: Gearbox, h, gears, quoted) -> RatioFit:
    funcs = derived_ratio_functions(gb)
    derived = {g: float(funcs[g](*h)) for g in quoted}
    residuals = {g: derived[g] / quoted[g] - 1 for g in quoted}
    return RatioFit(h, tuple(gears), derived, dict(quoted), residuals, ratio_symbols(gb))


@dataclass(frozen=True)
class ToothCounts:
    """Integer tooth counts of every set and the fit they give.

    Attributes
    ----------
    teeth
        Set -> ``{"sun": z_s, "ring": z_r}`` (Ravigneaux: ``sun1, sun2, ring``).
    fit
        The ratio fit at the ratios these tooth counts give.
    """

    teeth: Mapping[str, Mapping[str, int]]
    fit: RatioFit

    @property
    def h(self) -> tuple[float, ...]:
        """The ratios the tooth counts give, in :func:`ratio_symbols` order."""
        return self.fit.h


def _set_candidates(s: GearSet, target: Mapping[str, float], sun_range: range, planets: int,
                    min_planet: int) -> list[tuple[dict[str, int], dict[sp.Symbol, float]]]:
    """Assemblable tooth counts of set ``s`` within 1 % of the target ratios."""
    out = []
    if s.kind == "ravigneaux":
        h1, h2 = target["h1"], target["h2"]
        for zs2 in sun_range:
            for zs1, zr in itertools.product(_near(h1 * zs2), _near(h2 * zs2)):
                if (zr - zs1) % 2 or (zr + zs1) % planets or (zr - zs1) // 2 < min_planet:
                    continue
                out.append(({"sun1": zs1, "sun2": zs2, "ring": zr},
                            dict(zip(s.ratio_symbols, (zs1 / zs2, zr / zs2), strict=True))))
    else:
        h = target["h"]
        for zs in sun_range:
            for zr in _near(h * zs):
                planet = (zr - zs) // 2 if s.kind == "simple" else (zr - zs) // 4
                if (s.kind == "simple" and (zr - zs) % 2) or (zr + zs) % planets or planet < min_planet:
                    continue
                out.append(({"sun": zs, "ring": zr}, {s.ratio_symbols[0]: zr / zs}))
    def distance(c) -> float:
        return max(abs(v / target[n] - 1) for n, v in zip(_ratio_names(s), c[1].values(), strict=True))

    return sorted((c for c in out if distance(c) < 0.01), key=distance)


def fit_tooth_counts(
    ratio_fit: RatioFit | None = None,
    sun_range: range = range(20, 91),
    planets: int = 3,
    min_planet_teeth: int = 12,
    gearbox: Gearbox | None = None,
) -> ToothCounts:
    """Integer tooth counts near a ratio fit that can be assembled, minimising the same objective.

    Assembly conditions: a simple set's planet has ``(zr - zs)/2`` teeth and the long pinion
    of a Ravigneaux set ``(zr - zs1)/2`` (integers); for equally spaced planets ``zs + zr``
    is divisible by their number (``planets``); planets have at least ``min_planet_teeth``
    teeth.  Every combination of the sets' candidates (within 1 % of the fitted ratios) is
    tried when there are at most 500 000, otherwise the sets are improved one at a time.
    """
    gb = (gearbox or default_gearbox()).symbolic()
    ratio_fit = ratio_fit or fit_ratios(gearbox=gb)
    fitted = dict(zip(ratio_fit.symbols, ratio_fit.h, strict=True))
    syms = ratio_symbols(gb)
    funcs = derived_ratio_functions(gb)
    gears, quoted = ratio_fit.fitted_gears, ratio_fit.quoted
    per_set = [
        _set_candidates(s, {n: fitted[sym] for n, sym in zip(_ratio_names(s), s.ratio_symbols, strict=True)},
                        sun_range, planets, min_planet_teeth)
        for s in gb.sets
    ]
    empty = [s.name for s, c in zip(gb.sets, per_set, strict=True) if not c]
    if empty:
        raise ValueError(f"no assemblable tooth counts within 1 % of the fitted ratios for set(s) {empty}")

    def cost(choice) -> float:
        values = {k: v for _, r in choice for k, v in r.items()}
        h = [values[sym] for sym in syms]
        return sum(np.log(funcs[g](*h) / quoted[g]) ** 2 for g in gears)

    best = _search(per_set, cost)
    teeth = {s.name: t for s, (t, _) in zip(gb.sets, best, strict=True)}
    values = {k: v for _, r in best for k, v in r.items()}
    return ToothCounts(teeth, _report(gb, tuple(values[sym] for sym in syms), gears, quoted))


def _search(per_set, cost):
    if np.prod([len(c) for c in per_set], dtype=float) <= 500_000:
        return min(itertools.product(*per_set), key=cost)
    choice = [c[0] for c in per_set]  # start: each set's candidate nearest its fitted ratios
    improved = True
    while improved:
        improved = False
        for i, cands in enumerate(per_set):
            best = min(cands, key=lambda t, i=i: cost([*choice[:i], t, *choice[i + 1:]]))
            if cost([*choice[:i], best, *choice[i + 1:]]) < cost(choice) - 1e-15:
                choice[i] = best
                improved = True
    return tuple(choice)


def _near(x: float) -> range:
    return range(max(1, int(np.floor(x)) - 1), int(np.ceil(x)) + 2)
