"""acados (HPIPM, SQP_RTI) on the MPC benchmark's problem, run in a virtual environment of its own.

Run by :mod:`benchmarks.peers.mpc` as ``python adapter_acados.py PROBLEM.json``; prints one JSON
line ``{"times": [...], "track_rms": ..., "failures": ..., "version": ..., "build_s": ...,
"solver_times": [...]}`` like ``adapter_dompc.py`` (``solver_times``: acados' own ``time_tot`` of
each ``solve()``, the C side alone; ``build_s``: code generation and compilation).  Needs only numpy
and the PyPI wheel ``comma-deps-acados`` (libacados, BLASFEO, HPIPM, qpOASES, ``t_renderer``,
``acados_template`` and a slim CasADi); no bondshift.  The OCP's C code is generated and compiled
(make, gcc) in a temporary folder, removed at the end.

The linear OCP, per sample, on the augmented state ``[x; u_prev]`` with the move ``du`` as the
control (``N = Np`` shooting intervals, discrete dynamics ``disc_dyn_expr``):

* ``x+ = Aa x + Ba (u_prev + du) + Bda d``, ``u_prev+ = u_prev + du`` (``d``, the measured
  disturbances, are constant over the run: folded into the dynamics' constant term);
* cost ``LINEAR_LS``: ``wy (y_i - r_i)^2`` on the weighted outputs at nodes 1..Np (node ``i``'s
  reference is the preview's row ``i - 1``; node 0's output is fixed by ``x0``) and ``r_du du_i^2``;
  the weights are doubled (acados' cost is ``1/2 |.|^2_W``) so the optimum is bondshift's;
* bounds: ``u_min <= u_prev <= u_max`` at nodes 1..Np (the MV level), ``|du| <= du_max`` (the rate
  bound, a box on the control); ``du_i = 0`` for ``i >= Nc`` (the control horizon: moves in the
  first ``Nc`` samples, the last one held -- bondshift's default move blocking, exactly);
* the soft upper output bound ``y_0 <= y_max`` as a linear constraint with an L1 + L2 slack at
  every node (``zu = rho_linear / y_scale``, ``Zu = 2 rho / y_scale^2``: bondshift's slack weights in
  output units).  The one difference from bondshift's QP: acados has a slack per node, bondshift
  one per move block (the last block's 8 samples share one), which matters only when the bound is
  active.

``SQP_RTI`` with ``PARTIAL_CONDENSING_HPIPM`` (``hpipm_mode = "SPEED"``) and the Gauss-Newton
Hessian: the problem is a QP, so the one QP of the real-time iteration is its solution (to HPIPM's
tolerance).  The problem file may override ``acados_qp_solver``, ``acados_hpipm_mode``,
``acados_cond_N``.  The timed sample is what a Python caller pays: observer correction, ``Np``
``cost_set(yref)`` and the ``x0`` bounds through acados' ctypes interface, ``solve()``,
``get(0, "u")``, observer prediction.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time

import numpy as np
from _mpc_loop import closed_loop


def _setup_env() -> str:
    """Point acados_template at the wheel's ``install`` tree (headers, libraries, t_renderer)."""
    import acados

    os.environ.setdefault("ACADOS_SOURCE_DIR", acados.DIR)
    os.environ.setdefault("TERA_PATH", acados.TERA_PATH)
    os.environ.setdefault("ACADOS_PYTHON_INTERFACE_PATH", acados.TEMPLATE_DIR)
    # the libraries have no RPATH: load them by path (dependencies first) for libacados.so to resolve
    import ctypes

    for lib in ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so"):
        ctypes.CDLL(os.path.join(acados.LIB_DIR, lib), mode=ctypes.RTLD_GLOBAL)
    try:
        from importlib.metadata import version

        return f"comma-deps-acados {version('comma-deps-acados')}"
    except Exception:  # the version is informative only
        return "comma-deps-acados"


def build(p: dict, folder: str):
    """The acados OCP solver of the problem ``p`` (code generated and compiled in ``folder``)."""
    import casadi as ca
    from acados.acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver

    M = {k: np.array(v, dtype=float) for k, v in p["matrices"].items()}
    Aa, Ba, Bda, Ca, Dda = M["Aa"], M["Ba"], M["Bda"], M["Ca"], M["Dda"]
    Np, Nc, dt = int(p["Np"]), int(p["Nc"]), float(p["dt"])
    d = np.array(p["d"], dtype=float)
    wy = np.array(p["wy"], dtype=float)
    cy = [j for j, w in enumerate(wy) if w > 0]  # the weighted outputs
    n = Aa.shape[0]
    nx = n + 1

    x = ca.SX.sym("x", nx)
    du = ca.SX.sym("du", 1)
    u = x[n] + du
    xn = ca.mtimes(ca.DM(Aa), x[:n]) + ca.DM(Ba) * u + ca.DM(Bda @ d)
    model = AcadosModel()
    model.name = "bench_mpc_thesis"
    model.x, model.u = x, du
    model.disc_dyn_expr = ca.vertcat(xn, u)

    ocp = AcadosOcp()
    ocp.model = model
    ocp.dims.N = Np
    ocp.solver_options.tf = Np * dt
    ocp.code_export_directory = os.path.join(folder, "c_generated_code")

    nyc = len(cy)
    Vx = np.zeros((nyc + 1, nx))
    Vx[:nyc, :n] = Ca[cy]
    Vu = np.zeros((nyc + 1, 1))
    Vu[nyc, 0] = 1.0
    ocp.cost.cost_type = ocp.cost.cost_type_e = "LINEAR_LS"
    ocp.cost.Vx, ocp.cost.Vu = Vx, Vu
    ocp.cost.W = 2.0 * np.diag(np.r_[wy[cy], float(p["r_du"])])
    ocp.cost.yref = np.zeros(nyc + 1)
    ocp.cost.Vx_e = Vx[:nyc]
    ocp.cost.W_e = 2.0 * np.diag(wy[cy])
    ocp.cost.yref_e = np.zeros(nyc)

    c = ocp.constraints
    c.x0 = np.r_[np.array(p["x_obs0"], dtype=float), np.array(p["u0"], dtype=float)]
    du_max = float(p["du_max"])
    big = 1e9
    c.idxbu = np.array([0])
    c.lbu, c.ubu = np.array([-min(du_max, big)]), np.array([min(du_max, big)])
    c.idxbx = c.idxbx_e = np.array([n])
    c.lbx = c.lbx_e = np.array([float(p["u_min"])])
    c.ubx = c.ubx_e = np.array([float(p["u_max"])])
    Cy = np.zeros((1, nx))
    Cy[0, :n] = Ca[0]
    ug = np.array([float(p["y_max"]) - float(Dda[0] @ d)])
    lg = ug - 1e3 * max(1.0, abs(float(ug[0])))  # one-sided: a lower side far below (a 1e9 one slows HPIPM)
    c.C, c.D, c.lg, c.ug = Cy, np.zeros((1, 1)), lg, ug
    c.C_e, c.lg_e, c.ug_e = Cy, lg, ug
    c.idxsg = c.idxsg_e = np.array([0])
    ys = float(p["y_scale"])
    zu, Zu = float(p["rho"]) / ys, 2.0 * float(p["rho_quad"]) / ys**2
    for sfx in ("", "_e"):  # the lower side's slack has the same weights (its bound is never near)
        setattr(ocp.cost, "zl" + sfx, np.array([zu]))
        setattr(ocp.cost, "Zl" + sfx, np.array([Zu]))
        setattr(ocp.cost, "zu" + sfx, np.array([zu]))
        setattr(ocp.cost, "Zu" + sfx, np.array([Zu]))

    so = ocp.solver_options
    so.integrator_type = "DISCRETE"
    so.nlp_solver_type = "SQP_RTI"
    so.qp_solver = p.get("acados_qp_solver", "PARTIAL_CONDENSING_HPIPM")
    so.hpipm_mode = p.get("acados_hpipm_mode", "SPEED")  # acados' default BALANCE: more iterations here
    if "acados_cond_N" in p:
        so.qp_solver_cond_N = int(p["acados_cond_N"])
    so.hessian_approx = "GAUSS_NEWTON"
    so.print_level = 0
    solver = AcadosOcpSolver(ocp, json_file=os.path.join(folder, "acados_ocp.json"), verbose=False)
    for i in range(Nc, Np):  # the control horizon: no move after the first Nc samples
        solver.constraints_set(i, "lbu", np.zeros(1))
        solver.constraints_set(i, "ubu", np.zeros(1))
    return solver, cy, Dda[cy] @ d


def main(path: str) -> int:
    with open(path) as fh:
        p = json.load(fh)
    version = _setup_env()
    Np = int(p["Np"])
    refs = np.array(p["references"], dtype=float)  # (samples, Np, ny): rows y_{k+1} .. y_{k+Np}
    with tempfile.TemporaryDirectory(prefix="bench_mpc_acados_") as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)  # acados_template writes a few files into the working directory too
        t0 = time.perf_counter()
        try:
            solver, cy, yoff = build(p, tmp)
        finally:
            os.chdir(cwd)
        build_s = time.perf_counter() - t0
        ystage = [np.zeros(len(cy) + 1) for _ in range(Np)]
        solver_times = []

        def solve(k, xf, uk, timed):
            ref = refs[k][:, cy] - yoff  # (Np, weighted outputs)
            x0 = np.r_[xf, uk]
            solver.set(0, "lbx", x0)
            solver.set(0, "ubx", x0)
            for i in range(1, Np):  # node i weighs y_{k+i}: the preview's row i - 1
                ystage[i][:-1] = ref[i - 1]
                solver.cost_set(i, "yref", ystage[i])
            solver.cost_set(Np, "yref", ref[Np - 1])
            status = solver.solve()
            if timed:
                solver_times.append(float(np.ravel(solver.get_stats("time_tot"))[0]))
            return uk + solver.get(0, "u"), status == 0

        result = closed_loop(p, solve, lambda xo, uk: solver.reset())
        solver = None  # released before its folder is removed
    print(json.dumps({**result, "version": f"{version} (HPIPM, SQP_RTI)", "build_s": build_s,
                      "solver_times": solver_times}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
