"""Tuning shift controllers: the one cost of a simulated shift and the one search.

:class:`CostScales`, :func:`shift_cost`
    The dimensionless cost every controller is tuned on (peak jerk, clutch heat, tracking,
    speed-phase duration, constraint violations, completion).
:func:`log_search`
    Sobol screening then bounded Nelder-Mead in log10 of the tuned values, on any cost
    callable: the search behind every stored tuning (:mod:`shift_control.tunings`).
:func:`tune_pid`
    :func:`log_search` over PID gains (:class:`~controllers.pid.PIDGains`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from controllers.pid import PIDError, PIDGains
from controllers.pid import check_number as _number

__all__ = ["CostScales", "SearchResult", "TuningResult", "log_search", "shift_cost", "tune_pid"]


# ================================================================================== the cost
@dataclass(frozen=True)
class CostScales:
    """Scales of :func:`shift_cost` (a value a good shift reaches, so that each term is about 1).

    ``energy`` was 5000 J in the first tuning; it is 3500 J since the MIMO MPC's tuning: with
    5 kJ the MIMO MPC's optimum took 39 % off the PID's peak jerk and only 16 % off its heat
    (the issue asks 30 % and 20 %), i.e. the cost valued jerk more than the requirement does.
    The change was made after seeing that result and is not hidden: the PID's optimum is the
    same on both costs, the 5 kJ optimum of the MIMO MPC is kept as the ``comfort`` tuning
    (:data:`shift_control.tunings.MIMO_MPC_COMFORT_TUNING`).
    """

    peak_jerk: float = 5.0
    energy: float = 3500.0
    tracking: float = 5.0
    duration_tolerance: float = 0.2

    def __post_init__(self):
        for name in ("peak_jerk", "energy", "tracking", "duration_tolerance"):
            _number(f"cost scale {name}", getattr(self, name), positive=True)


def shift_cost(metrics: Mapping, target: float, scales: CostScales = CostScales()) -> float:
    """The tuning cost of one simulated shift (dimensionless), the same for every controller.

    .. math::

        J = \\frac{\\hat j}{5\\,\\mathrm{m/s^3}} + \\frac{E}{3.5\\,\\mathrm{kJ}}
          + \\frac{e_{rms}}{5\\,\\mathrm{rad/s}}
          + \\Big(\\frac{T_{speed} - T}{0.2\\,T}\\Big)^2 + 10\\,n_{viol} + 10\\,[\\text{not completed}]

    with the peak filtered jerk :math:`\\hat j` over the shift (``peak_jerk_mps3``), the
    clutch friction energy :math:`E` (``clutch_energy_J``), the RMS input-speed tracking
    error :math:`e_{rms}` over the speed phase (``speed_tracking_rms_rads``, 0 when absent or
    NaN), the measured speed-phase duration :math:`T_{speed}` (``speed_phase_s``) against the
    target :math:`T` (20 % off costs as much as a 5 m/s^3 peak), constraint violations
    (``constraint_violations``) and an incomplete shift (``oncoming_locked`` and
    ``offgoing_released``); the scales are :class:`CostScales`.  A non-finite cost is 1e6.
    """
    track = metrics.get("speed_tracking_rms_rads", 0.0)
    track = 0.0 if not math.isfinite(track) else track
    done = metrics.get("oncoming_locked", True) and metrics.get("offgoing_released", True)
    c = (metrics["peak_jerk_mps3"] / scales.peak_jerk + metrics["clutch_energy_J"] / scales.energy
         + track / scales.tracking
         + ((metrics["speed_phase_s"] - target) / (scales.duration_tolerance * target)) ** 2
         + 10.0 * metrics.get("constraint_violations", 0) + (0.0 if done else 10.0))
    return float(c) if math.isfinite(c) else 1e6


# ================================================================================= the search
@dataclass(frozen=True)
class SearchResult:
    """Outcome of :func:`log_search`.

    Attributes
    ----------
    values, cost
        The best values found (name -> value) and their cost.
    start_values, start_cost
        The best screening point (where Nelder-Mead started) and its cost.
    n_evaluations
        Calls of the cost function.
    history
        ``(values, cost)`` of every evaluation, in order.
    success, message
        From ``scipy.optimize.minimize``.
    """

    values: Mapping[str, float]
    cost: float
    start_values: Mapping[str, float]
    start_cost: float
    n_evaluations: int
    history: tuple[tuple[Mapping[str, float], float], ...] = field(repr=False)
    success: bool = True
    message: str = ""


def log_search(
    cost: Callable[[dict[str, float]], float],
    bounds: Mapping[str, tuple[float, float]],
    *,
    x0: Mapping[str, float] | None = None,
    integers: Mapping[str, int] | None = None,
    n_screen: int = 16,
    max_evaluations: int = 80,
    sweep_points: int = 0,
    seed: int = 0,
    failure_cost: float = 1e6,
    xatol: float = 0.01,
    fatol: float = 1e-4,
    error: type[Exception] = ValueError,
) -> SearchResult:
    """Minimise ``cost(values)`` over a log10 box: the one search of every stored tuning.

    Procedure (deterministic for a given ``seed``):

    1. Every value :math:`v` is searched as :math:`\\log_{10} v` within its bounds (tuned
       values span decades; relative steps matter).
    2. **Screening**: the centre of the log box (or ``x0``, clipped into the box) and the first
       ``n_screen - 1`` points of a scrambled Sobol sequence (``scipy.stats.qmc``, ``seed``)
       are evaluated.
    3. **Nelder-Mead** (``scipy.optimize.minimize``, bounded, adaptive; the initial simplex is
       the best screening point and one vertex per axis a fifth of the box away, inwards)
       until the simplex is within ``xatol`` decades and ``fatol`` in cost, or the budget of
       ``max_evaluations`` (screening included) is spent.  With ``n_screen=1`` and ``x0`` the
       search is a second round from ``x0``.
    4. **Axis sweep** (with ``sweep_points`` > 0): from the best point so far, each value in
       turn (in the box's order) is set to ``sweep_points`` levels evenly spaced in log10 from its
       lower to its upper bound, the others held, and the best of them kept when it costs less
       (one pass; ``len(bounds) * sweep_points`` evaluations besides ``max_evaluations``).
       Nelder-Mead in a box of six or more values moves little within 80 evaluations: the
       seven-speed's POUS 5 -> 6 and 6 -> 7 MIMO MPC tunings had a lower cost at the handover
       time's lower bound than where their searches ended, and a second round of 80 or 200
       evaluations from them did not get there (``docs/experiments.md``, experiment 6, session 7).
    5. A cost that raises ``ValueError``, ``ArithmeticError`` or ``RuntimeError`` or is not
       finite counts as ``failure_cost``.

    Parameters
    ----------
    cost
        Values (name -> value, every name of ``bounds``) -> cost.
    bounds
        Name -> ``(lo, hi)`` with ``0 < lo < hi``.
    x0
        Optional start (replaces the box centre in the screening).
    integers
        Names rounded to an integer before ``cost`` sees them, with the smallest allowed
        integer (e.g. ``{"Np": Nc}``).
    sweep_points
        Levels per value of the axis sweep (0: none; else at least 2).
    error
        The exception class raised for bad arguments.

    Raises
    ------
    Exception
        ``error`` for empty or bad bounds, an ``x0`` or ``integers`` name not in ``bounds``,
        or a bad budget.
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    names = list(bounds)
    if not names:
        raise error("give bounds for at least one value")
    integers = dict(integers or {})
    unknown = sorted((set(x0 or {}) | set(integers)) - set(names))
    if unknown:
        raise error(f"{unknown} not in the search box {names}")
    lo, hi = [], []
    for n in names:
        b = tuple(bounds[n])
        if len(b) != 2:
            raise error(f"bounds of {n} must be (lo, hi), found {bounds[n]!r}")
        for which, v in zip(("lower", "upper"), b, strict=True):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not v > 0:
                raise error(f"{which} bound of {n} must be positive, found {v!r}")
        if not b[0] < b[1]:
            raise error(f"bounds of {n} must satisfy lo < hi, found {b}")
        lo.append(math.log10(b[0]))
        hi.append(math.log10(b[1]))
    lo_a, hi_a = np.array(lo), np.array(hi)
    if isinstance(n_screen, bool) or not isinstance(n_screen, int) or n_screen < 1:
        raise error(f"n_screen must be a positive integer, found {n_screen!r}")
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int) or max_evaluations <= n_screen:
        raise error(f"max_evaluations must be an integer above n_screen = {n_screen}, found {max_evaluations!r}")
    if isinstance(sweep_points, bool) or not isinstance(sweep_points, int) or sweep_points < 0 or sweep_points == 1:
        raise error(f"sweep_points must be 0 (no sweep) or an integer of at least 2, found {sweep_points!r}")

    def values_at(z: np.ndarray) -> dict[str, float]:
        out = {n: float(10.0 ** np.clip(zi, a, b)) for n, zi, a, b in zip(names, z, lo, hi, strict=True)}
        for n, smallest in integers.items():
            out[n] = max(int(smallest), round(out[n]))
        return out

    history: list[tuple[dict[str, float], float]] = []
    visited: list[np.ndarray] = []

    def f(z) -> float:
        visited.append(np.clip(np.asarray(z, dtype=float), lo_a, hi_a))
        v = values_at(np.asarray(z, dtype=float))
        try:
            c = float(cost(dict(v)))
        except (ValueError, ArithmeticError, RuntimeError):
            c = failure_cost
        if not math.isfinite(c):
            c = failure_cost
        history.append((v, c))
        return c

    if x0 is not None:
        start = np.array([math.log10(max(float(x0[n]), 1e-300)) if n in x0 else 0.5 * (a + b)
                          for n, a, b in zip(names, lo, hi, strict=True)])
    else:
        start = 0.5 * (lo_a + hi_a)
    points = [np.clip(start, lo_a, hi_a)]
    if n_screen > 1:
        unit = qmc.Sobol(len(names), scramble=True, seed=seed).random_base2(math.ceil(math.log2(n_screen - 1)))
        points += [lo_a + u * (hi_a - lo_a) for u in unit[: n_screen - 1]]
    costs = [f(p) for p in points]
    best = int(np.argmin(costs))
    z0, c0 = points[best], costs[best]
    simplex = np.tile(z0, (len(names) + 1, 1))
    for i in range(len(names)):
        step = 0.2 * (hi_a[i] - lo_a[i])
        simplex[i + 1, i] = z0[i] + step if z0[i] + step <= hi_a[i] else z0[i] - step
    res = minimize(f, z0, method="Nelder-Mead", bounds=list(zip(lo, hi, strict=True)),
                   options={"maxfev": max_evaluations - len(points), "xatol": xatol, "fatol": fatol,
                            "adaptive": True, "initial_simplex": simplex})
    if sweep_points:
        _axis_sweep(f, visited, history, lo_a, hi_a, sweep_points)
    v_best, c_best = min(history, key=lambda item: item[1])
    return SearchResult(values=v_best, cost=c_best, start_values=values_at(z0), start_cost=c0,
                        n_evaluations=len(history), history=tuple(history), success=bool(res.success),
                        message=str(res.message))


def _axis_sweep(f, visited: list[np.ndarray], history: list, lo: np.ndarray, hi: np.ndarray, levels: int) -> None:
    """Step 4 of :func:`log_search`: one pass over the axes from the best point, ``levels`` log levels per axis."""
    i_best = min(range(len(history)), key=lambda i: history[i][1])
    z_best, c_best = visited[i_best].copy(), history[i_best][1]
    for axis in range(z_best.size):
        for level in np.linspace(lo[axis], hi[axis], levels):
            if abs(level - z_best[axis]) < 1e-9:
                continue
            z = z_best.copy()
            z[axis] = level
            c = f(z)
            if c < c_best:
                z_best, c_best = z, c


# ================================================================================== PID gains
@dataclass(frozen=True)
class TuningResult:
    """Outcome of :func:`tune_pid`: :class:`SearchResult` with the values as :class:`~controllers.pid.PIDGains`.

    Attributes
    ----------
    gains, cost
        The best gains found and their cost.
    start_gains, start_cost
        The best screening point (where Nelder-Mead started) and its cost.
    n_evaluations
        Calls of the cost function.
    history
        ``(gains, cost)`` of every evaluation, in order.
    success, message
        From ``scipy.optimize.minimize``.
    """

    gains: PIDGains
    cost: float
    start_gains: PIDGains
    start_cost: float
    n_evaluations: int
    history: tuple[tuple[PIDGains, float], ...] = field(repr=False)
    success: bool = True
    message: str = ""


_TUNED = ("kp", "ki", "kd")


def tune_pid(
    simulate_cost: Callable[[PIDGains], float],
    bounds: Mapping[str, tuple[float, float]],
    *,
    fixed: Mapping[str, float] | None = None,
    x0: PIDGains | None = None,
    n_screen: int = 8,
    max_evaluations: int = 60,
    seed: int = 0,
    failure_cost: float = 1e6,
    xatol: float = 0.01,
    fatol: float = 1e-4,
) -> TuningResult:
    """Tune PID gains by minimising ``simulate_cost(gains)`` with :func:`log_search`.

    Parameters
    ----------
    simulate_cost
        Gains -> cost (e.g. run a scenario with the ``pid`` controller of
        :mod:`shift_control.registry` and apply :func:`shift_cost`).
    bounds
        ``{"kp": (lo, hi), "ki": (lo, hi), "kd": (lo, hi)}`` (any subset), ``0 < lo < hi``.
    fixed
        Values of the gains that are not tuned (default 0 for a missing ``kd``/``ki``, and
        ``tf`` if given).
    x0
        Optional starting gains (replaces the centre in the screening).
    n_screen, max_evaluations, seed, failure_cost, xatol, fatol
        As :func:`log_search`.

    Raises
    ------
    PIDError
        For unknown gain names, bad bounds, a gain both tuned and fixed, or a bad budget.
    """
    fixed = dict(fixed or {})
    unknown = sorted((set(bounds) | set(fixed)) - {*_TUNED, "tf"})
    if unknown:
        raise PIDError(f"unknown gain(s) {unknown}; tunable gains are {list(_TUNED)} (tf may be fixed)")
    names = [n for n in _TUNED if n in bounds]
    if not names:
        raise PIDError("give bounds for at least one of kp, ki, kd")
    if "tf" in bounds:
        raise PIDError("tf can be fixed, not tuned")
    both = sorted(set(names) & set(fixed))
    if both:
        raise PIDError(f"gain(s) {both} are both tuned and fixed")

    def gains(values: Mapping[str, float]) -> PIDGains:
        v = {"kd": 0.0, "ki": 0.0, **fixed, **values}
        return PIDGains(kp=v.get("kp", 0.0), ki=v["ki"], kd=v["kd"], tf=v.get("tf"))

    start = None if x0 is None else {n: getattr(x0, n) for n in names}
    r = log_search(lambda v: simulate_cost(gains(v)), {n: bounds[n] for n in names}, x0=start, n_screen=n_screen,
                   max_evaluations=max_evaluations, seed=seed, failure_cost=failure_cost, xatol=xatol, fatol=fatol,
                   error=PIDError)
    return TuningResult(gains=gains(r.values), cost=r.cost, start_gains=gains(r.start_values),
                        start_cost=r.start_cost, n_evaluations=r.n_evaluations,
                        history=tuple((gains(v), c) for v, c in r.history), success=r.success, message=r.message)
