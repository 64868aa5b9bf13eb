"""What one run may ask for: the upper bounds on simulated time, controller steps and sweep size.

A request beyond a bound is refused before anything runs, in one line that names the value,
the bound and the way out (issue #17: ``--duration 1e30`` and a pedal CSV ending at 1e9 s hung,
a sweep grid of 2e10 runs hung and one of 1e8 ended in ``MemoryError``).

=============================  ===========  ==============================================
bound                          value        where it is checked
=============================  ===========  ==============================================
:data:`MAX_SHIFT_DURATION_S`   60 s         ``ShiftScenario`` (``simulate``, ``compare``,
                                            scenario files, sweeps)
:data:`MAX_CYCLE_DURATION_S`   7200 s       ``bondshift cycle`` (built-in and CSV profiles)
:data:`MAX_CONTROL_STEPS`      1 000 000    duration / dt of a shift or a cycle
:data:`MAX_SWEEP_RUNS`         250 000      a sweep spec's design, counted before it is built
=============================  ===========  ==============================================
"""

from __future__ import annotations

import math

__all__ = [
    "MAX_CONTROL_STEPS",
    "MAX_CYCLE_DURATION_S",
    "MAX_SHIFT_DURATION_S",
    "MAX_SWEEP_RUNS",
    "check_duration",
]

MAX_SHIFT_DURATION_S = 60.0
"""Longest simulated time of one shift [s]: a shift takes about a second, a minute is ample to settle."""

MAX_CYCLE_DURATION_S = 7200.0
"""Longest drive cycle [s] (2 h; WLTC is 1800 s): longer profiles are split into several cycles."""

MAX_CONTROL_STEPS = 1_000_000
"""Most controller sample steps of one run (duration / dt): 60 s at 0.1 ms, 2 h at 7.2 ms."""

MAX_SWEEP_RUNS = 250_000
"""Most runs in one sweep design.  The design is expanded in memory (about 1.5 kB and 20 us per
run, measured: 1e5 runs took 2 s and 150 MB), and 250 000 runs of 70 ms are about 5 CPU-hours;
a larger campaign is several specs (or several result folders)."""


def check_duration(value: float, limit: float, what: str, *, dt: float | None = None,
                   error: type[Exception] = ValueError, hint: str = "") -> float:
    """``value`` if it is at most ``limit`` seconds (and at most :data:`MAX_CONTROL_STEPS` steps of ``dt``).

    Parameters
    ----------
    value : float
        Simulated time asked for [s].
    limit : float
        Its bound [s] (:data:`MAX_SHIFT_DURATION_S` or :data:`MAX_CYCLE_DURATION_S`).
    what : str
        Names the value in the message (an option, a key, a file).
    dt : float, optional
        Sample time [s]; checked only when it is a positive finite number (its own checks
        belong to its validation).
    error : type of Exception
        Raised on failure (a ``ValueError`` subclass of the caller: ``ScenarioError``, ...).
    hint : str
        Appended to the message (how to fix it).

    Returns
    -------
    float
        ``value``.

    Raises
    ------
    ValueError
        (or the class given as ``error``) ``what must be at most 60 s of simulated time, found 1e+30`` (NaN and infinity
        included), or the number of steps of ``dt`` that it would take.
    """
    tail = f"; {hint}" if hint else ""
    if not (isinstance(value, int | float) and value <= limit):  # NaN fails the comparison
        raise error(f"{what} must be at most {limit:g} s of simulated time "
                    f"(bondshift.limits), found {value!r}{tail}")
    if dt is not None and isinstance(dt, int | float) and math.isfinite(dt) and dt > 0:
        steps = value / dt
        if steps > MAX_CONTROL_STEPS:
            raise error(f"{what} {value:g} s at a sample time of {dt:g} s is {steps:.3g} steps, more than the "
                        f"{MAX_CONTROL_STEPS:,} a run may take (bondshift.limits); use a longer sample time or "
                        f"a shorter run{tail}")
    return value
