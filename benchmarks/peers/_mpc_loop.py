"""The closed loop the MPC peers' adapters time: observer, one solver step, plant (no bondshift needed).

Imported by ``adapter_dompc.py`` and ``adapter_acados.py``, which run in the peers' own virtual
environments as scripts (this file is beside them, so on their ``sys.path``).  The problem file
(``benchmarks/bench_mpc.py``) carries the augmented prediction model ``Aa, Ba, Bda``, the observer
gain ``L`` with its output matrices ``Cm, Dm``, the plant ``plant_A, plant_Bu, plant_Bd, plant_C``,
the constant measured disturbance ``d``, the initial states and the tracked ramp.  Each sample:

.. math::

    \\hat x_f = \\hat x + L\\,(y_k - C_m \\hat x - D_m d),\\quad
    u_k = \\text{solve}(k, \\hat x_f, u_{k-1}),\\quad
    \\hat x \\leftarrow A_a \\hat x_f + B_a u_k + B_{da} d

is timed (observer update, solve and prediction, as bondshift's own step is timed), then the
plant advances.  Run 0 warms up and is not timed; the tracking error is that of run 1's first 45
samples.
"""

from __future__ import annotations

import time

import numpy as np


def closed_loop(p: dict, solve, reset=None) -> dict:
    """Time ``p["runs"]`` closed-loop runs of ``solve(k, x_filtered, u_previous, timed) -> (u, ok)``.

    ``reset(x_observer0, u0)``, when given, is called before each run.  Returns ``times`` [s per
    sample], ``track_rms`` (the output's error against the ramp) and ``failures`` (samples whose
    ``ok`` was False in the timed runs).
    """
    M = {k: np.array(v, dtype=float) for k, v in p["matrices"].items()}
    Aa, Ba, Bda = M["Aa"], M["Ba"], M["Bda"]
    L, Cm, Dm = M["L"], M["Cm"], M["Dm"]
    PA, PB, PBd, PC = M["plant_A"], M["plant_Bu"], M["plant_Bd"], M["plant_C"]
    d = np.array(p["d"], dtype=float)
    ramp = np.array(p["ramp"], dtype=float)
    samples = len(p["references"])
    times, errs, failures = [], [], 0
    for run in range(int(p["runs"]) + 1):  # the first run warms up (not timed)
        xp = np.array(p["x_plant0"], dtype=float)
        xo = np.array(p["x_obs0"], dtype=float)
        uk = np.array(p["u0"], dtype=float)
        if reset is not None:
            reset(xo, uk)
        yk = PC @ xp
        for k in range(samples):
            t0 = time.perf_counter()
            xf = xo + L @ (yk - Cm @ xo - Dm @ d)
            uk, ok = solve(k, xf, uk, run > 0)
            xo = Aa @ xf + Ba @ uk + Bda @ d
            t1 = time.perf_counter()
            failures += (not ok) and run > 0
            xp = PA @ xp + PB @ uk + PBd @ d
            yk = PC @ xp
            if run:
                times.append(t1 - t0)
                if run == 1 and k < 45:
                    errs.append(yk[0] - ramp[k])
    return {"times": times, "track_rms": float(np.sqrt(np.mean(np.square(errs)))), "failures": int(failures)}
