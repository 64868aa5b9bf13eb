"""do-mpc (IPOPT) on the MPC benchmark's problem, run in the MPC peers' own virtual environment.

Run by :mod:`benchmarks.peers.mpc` as ``python adapter_dompc.py PROBLEM.json``; prints one JSON
line ``{"times": [...], "track_rms": ..., "failures": ..., "version": ...}``.  Needs only numpy,
CasADi and do-mpc (no bondshift): the problem file carries the prediction model, the weights and
bounds, the observer (gain and matrices, as :class:`controllers.mpc.DisturbanceObserver` has them),
the plant, the measured disturbances and the reference previews of every sample, all written by
``benchmarks/bench_mpc.py``.

do-mpc 5 API used (from its sources): ``do_mpc.model.Model("discrete")``, ``set_variable``,
``set_rhs``, ``set_expression``; ``do_mpc.controller.MPC`` with ``settings.n_horizon``,
``t_step``, ``store_full_solution``, ``supress_ipopt_output()``, ``set_objective``,
``set_rterm`` (the move penalty), ``bounds``, ``set_nl_cons(..., soft_constraint=True)`` (the soft
output bound), ``set_tvp_fun`` (references and disturbances over the horizon) and ``make_step``.
do-mpc has no control horizon or move blocking (all ``Np`` moves are free) and no direct rate
bound: it solves a larger problem with simpler bounds, by IPOPT (an interior-point NLP solver).
"""

from __future__ import annotations

import json
import sys
import warnings

import numpy as np
from _mpc_loop import closed_loop


def main(path: str) -> int:
    with open(path) as fh:
        p = json.load(fh)
    import casadi as ca
    import do_mpc

    A = {k: np.array(v, dtype=float) for k, v in p["matrices"].items()}
    Np, dt, ny, nmd = int(p["Np"]), float(p["dt"]), int(p["ny"]), int(p["nmd"])
    refs = np.array(p["references"], dtype=float)  # (samples, Np, ny): rows y_{k+1} .. y_{k+Np}
    d = np.array(p["d"], dtype=float)
    N = A["Aa"].shape[0]

    m = do_mpc.model.Model("discrete")
    x = m.set_variable("_x", "x", shape=(N, 1))
    u = m.set_variable("_u", "u", shape=(1, 1))
    m.set_variable("_tvp", "r", shape=(ny, 1))
    dv = m.set_variable("_tvp", "d", shape=(nmd, 1))

    def mul(M, v):
        return ca.mtimes(ca.DM(M), v)

    m.set_rhs("x", mul(A["Aa"], x) + mul(A["Ba"], u) + mul(A["Bda"], dv))
    m.set_expression("y", mul(A["Ca"], x) + mul(A["Dda"], dv))
    m.setup()
    x, r, y = m.x["x"], m.tvp["r"], m.aux["y"]
    ctl = do_mpc.controller.MPC(m)
    ctl.settings.n_horizon = Np
    ctl.settings.t_step = dt
    ctl.settings.store_full_solution = False
    ctl.settings.supress_ipopt_output()
    e = y - r
    ctl.set_objective(lterm=sum(float(w) * e[j] ** 2 for j, w in enumerate(p["wy"]) if w > 0), mterm=0 * x[0])
    ctl.set_rterm(u=float(p["r_du"]))
    ctl.bounds["lower", "_u", "u"] = float(p["u_min"])
    ctl.bounds["upper", "_u", "u"] = float(p["u_max"])
    ctl.set_nl_cons("ymax", y[0], ub=float(p["y_max"]), soft_constraint=True, penalty_term_cons=float(p["rho"]))
    tvp = ctl.get_tvp_template()
    state = {"k": 0}

    def tvp_fun(t_now):
        ref = refs[min(state["k"], len(refs) - 1)]
        for k in range(Np + 1):  # do-mpc's stage k weighs y_k: its reference is row k-1
            tvp["_tvp", k, "r"] = ref[min(max(k - 1, 0), Np - 1)]
            tvp["_tvp", k, "d"] = d
        return tvp

    ctl.set_tvp_fun(tvp_fun)
    ctl.setup()

    def reset(xo, uk):
        ctl.x0 = xo.copy()
        ctl.u0 = uk.copy()
        ctl.set_initial_guess()

    def solve(k, xf, uk, timed):
        state["k"] = k
        u = np.asarray(ctl.make_step(xf.reshape(-1, 1)), dtype=float).ravel()
        return u, bool(ctl.solver_stats.get("success", True))

    result = closed_loop(p, solve, reset)
    print(json.dumps({**result, "version": f"do-mpc {do_mpc.__version__}, casadi {ca.__version__} (IPOPT)"}))
    return 0


if __name__ == "__main__":
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raise SystemExit(main(sys.argv[1]))
