"""The constrained offset-free MPC step as self-contained C (no Python, no heap at run time).

:func:`export_controller` writes ``<id>.h`` and ``<id>.c`` for a
:class:`controllers.mpc.OffsetFreeMPC`: the complete sample of :meth:`OffsetFreeMPC.update`
with the numbers of the Python controller as ``static const`` arrays:

1. the fused product ``v = Mo w`` on ``w = [x_pred; y; u_prev; D; R; U_t; 1]`` (Kalman
   correction, the condensed QP's linear term, the raw bound vectors, the MV-independent part
   of the observer prediction);
2. the bounds: rate limits, MV levels relaxed to what the rate can reach, soft output rows;
3. the QP ``min 1/2 z'Hz + f'z, lbx <= z <= ubx, lbg <= Gz <= ubg`` by the Goldfarb-Idnani
   dual active-set method of :class:`controllers.qp.NumpyQPSolver` (same steps, same
   tolerances), in fixed-size arrays of the controller struct;
4. the first move clipped to its bounds, applied; ``x_pred <- v_x + B_a u``.

When the QP fails (infeasible or iteration limit) the step holds the MV as far as the bounds
allow and returns the negative status, as the Python controller does without a fallback
controller (the PID fallback of the shift controllers is not part of the C).

API (sizes as macros ``<ID>_N`` augmented states, ``<ID>_NYM`` measured outputs, ``<ID>_NU``
MVs, ``<ID>_NMD`` measured disturbances, ``<ID>_NY`` outputs, ``<ID>_NP`` horizon)::

    <id>_t ctl;                                   /* static or on the stack: all storage inside */
    <id>_init(&ctl, x_pred0, u_prev0);
    int status = <id>_step(&ctl, y, R, D, Ut, u_min, u_max, u);  /* 1 optimal, < 0 failure */

``R`` is ``NP x NY`` (samples k+1 .. k+Np, row-major), ``D`` ``NP x NMD`` (samples k .. k+Np-1),
``Ut`` ``NP x NU`` or ``NULL`` (the settings' targets), ``u_min``/``u_max`` ``NU`` or ``NULL``
(the settings' bounds).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import check_target, replace_folder, staging_folder
from .errors import ExportError
from .naming import c_identifier

__all__ = ["ControllerData", "controller_data", "export_controller", "replay_harness", "write_test_vectors"]

BIG = 1e300
"""Infinite bounds in the C arrays (never violated: slack stays positive)."""


@dataclass(frozen=True)
class ControllerData:
    """The numbers of one :class:`~controllers.mpc.OffsetFreeMPC` sample (see the module docstring)."""

    N: int
    nym: int
    nu: int
    nmd: int
    ny: int
    Np: int
    Nc: int
    n_z: int
    n_rows: int
    nsu: int
    nsl: int
    Mo: np.ndarray
    H_inv: np.ndarray
    G: np.ndarray
    row_norm: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    cum: np.ndarray
    Ba: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    u_target: np.ndarray
    tol: float
    max_iter: int

    @property
    def n_w(self) -> int:
        """Length of ``w``."""
        return self.Mo.shape[1]


def controller_data(ctl) -> ControllerData:
    """Extract the C's numbers from a built :class:`~controllers.mpc.OffsetFreeMPC`.

    Raises
    ------
    ExportError
        For an object that is not an OffsetFreeMPC.
    """
    from controllers.mpc import OffsetFreeMPC
    from controllers.qp import NumpyQPSolver

    if not isinstance(ctl, OffsetFreeMPC):
        raise ExportError(f"export_controller needs a controllers.mpc.OffsetFreeMPC, found {type(ctl).__name__}")
    mpc = ctl.mpc
    ref = NumpyQPSolver().setup(mpc.H, mpc.G)  # the same H^-1 and row norms as the Python fallback
    n, m = mpc.H.shape[0], mpc.G.shape[0]
    return ControllerData(
        N=mpc.N, nym=ctl._nym, nu=mpc.nu, nmd=mpc.nmd, ny=mpc.ny, Np=mpc.Np, Nc=mpc.Nc, n_z=n, n_rows=m,
        nsu=mpc._nsu, nsl=mpc._nsl, Mo=np.array(ctl._Mo), H_inv=np.array(ref._Hinv), G=np.array(mpc.G),
        row_norm=np.array(ref._row_norm[: n + m]), lbx=np.array(mpc._lbx), ubx=np.array(mpc._ubx),
        cum=np.array(mpc._cum), Ba=np.array(ctl._Ba), u_min=np.array(mpc.u_min), u_max=np.array(mpc.u_max),
        u_target=np.array(mpc.u_target), tol=ref.tol, max_iter=ref._limit,
    )


def _num(v: float) -> str:
    v = float(v)
    if math.isinf(v):
        return repr(BIG if v > 0 else -BIG)
    if math.isnan(v):
        raise ExportError("a controller matrix holds NaN; rebuild the controller")
    return repr(v)


def _array(name: str, values, ctype: str = "double") -> str:
    flat = np.asarray(values, dtype=float).ravel()
    fmt = _num if ctype == "double" else (lambda v: str(int(v)))
    body = ", ".join(fmt(v) for v in flat) if flat.size else "0"
    lines, line = [], []
    for item in body.split(", "):
        line.append(item)
        if len(line) == 6:
            lines.append(", ".join(line))
            line = []
    if line:
        lines.append(", ".join(line))
    return f"static const {ctype} {name}[{max(flat.size, 1)}] = {{\n    " + ",\n    ".join(lines) + "\n};"


def controller_header(ident: str, d: ControllerData) -> str:
    """The text of ``<id>.h``."""
    up = ident.upper()
    nc = 2 * (d.n_z + d.n_rows)
    q = d.n_z  # the active set never holds more than n linearly independent normals
    return f"""/* Generated by bondshift (export.controller): the offset-free MPC sample, no heap. */
#ifndef {up}_H
#define {up}_H
#ifdef __cplusplus
extern "C" {{
#endif
#define {up}_N {d.N}      /* augmented states (plant, actuator, disturbance) */
#define {up}_NYM {d.nym}  /* measured outputs */
#define {up}_NU {d.nu}    /* manipulated variables */
#define {up}_NMD {d.nmd}  /* measured disturbances */
#define {up}_NY {d.ny}    /* outputs (references) */
#define {up}_NP {d.Np}    /* prediction horizon [samples] */
#define {up}_NZ {d.n_z}   /* QP variables */
#define {up}_NG {d.n_rows} /* QP rows */

typedef struct {{
    double x_pred[{d.N}];   /* observer prediction x(k|k-1) */
    double u_prev[{d.nu}];  /* MV applied last */
    double x_hat[{d.N}];    /* observer correction x(k|k) of the last step */
    int iterations;          /* QP iterations of the last step */
    /* work arrays */
    double w[{d.n_w}];
    double v[{d.Mo.shape[0]}];
    double lb[{d.n_z + d.n_rows}];
    double ub[{d.n_z + d.n_rows}];
    double z[{d.n_z}];
    double mult[{q + 1}];
    int active[{q + 1}];
    double hn[{d.n_z * (q + 1)}];
    double sys[{(q + 1) * (q + 1)}];
    double r[{q + 1}];
    double s[{d.n_z}];
    double hc[{d.n_z}];
    double cp[{d.n_z}];
    double slack[{nc}];
}} {ident}_t;

/* x_pred0: augmented state estimate (e.g. the Python observer's after reset), u_prev0: MVs applied */
void {ident}_init({ident}_t *c, const double *x_pred0, const double *u_prev0);
/* One sample; returns 1 (optimal) or < 0 (-1 infeasible, -2 iteration limit: the MV is held) */
int {ident}_step({ident}_t *c, const double *y, const double *R, const double *D, const double *Ut,
                 const double *u_min, const double *u_max, double *u);
#ifdef __cplusplus
}}
#endif
#endif
"""


def controller_source(ident: str, d: ControllerData) -> str:
    """The text of ``<id>.c``."""
    N, nym, nu, nmd, ny, Np, Nc = d.N, d.nym, d.nu, d.nmd, d.ny, d.Np, d.Nc
    n, m = d.n_z, d.n_rows
    ncl = Nc * nu
    nv = d.Mo.shape[0]
    off = N + nym
    rows, cols = np.nonzero(d.Mo)  # row-major order: the product skips exact zeros (same rounding)
    row_ptr = np.searchsorted(rows, np.arange(nv + 1))
    consts = [
        _array("MO_VAL", d.Mo[rows, cols]), _array("MO_COL", cols, "int"), _array("MO_ROW", row_ptr, "int"),
        _array("HINV", d.H_inv), _array("GM", d.G), _array("ROWN", d.row_norm),
        _array("LBX", d.lbx), _array("UBX", d.ubx), _array("CUM", d.cum), _array("BA", d.Ba),
        _array("UTGT", np.tile(d.u_target, Np)),
    ]
    return f"""/* Generated by bondshift (export.controller). */
#include <math.h>
#include <string.h>
#include "{ident}.h"

#define N {N}
#define NYM {nym}
#define NU {nu}
#define NMD {nmd}
#define NY {ny}
#define NPH {Np}
#define NCL {ncl}
#define NZ {n}
#define NG {m}
#define NB (NZ + NG)
#define NCON (2 * NB)
#define NV {nv}
#define NW {d.n_w}
#define NSU {d.nsu}
#define NSL {d.nsl}
#define OFF_U {off}
#define OFF_D {off + nu}
#define OFF_R {off + nu + Np * nmd}
#define OFF_T {off + nu + Np * nmd + Np * ny}
#define V_F N
#define V_LO (N + NZ)
#define V_HI (N + NZ + NCL)
#define V_UB (N + NZ + 2 * NCL)
#define V_LB (N + NZ + 2 * NCL + NSU)
#define V_X (NV - N)
#define TOL {d.tol!r}
#define MAX_ITER {d.max_iter}
#define BIGV 1e300

{chr(10).join(consts)}

void {ident}_init({ident}_t *c, const double *x_pred0, const double *u_prev0) {{
    memset(c, 0, sizeof *c);
    for (int i = 0; i < N; i++) c->x_pred[i] = x_pred0[i];
    for (int j = 0; j < NU; j++) c->u_prev[j] = u_prev0[j];
}}

/* constraint i of c_i' z >= b_i: i < NB the rows of [I; G] (lower bounds), else minus them (upper) */
static double row_dot(int i, const double *z) {{
    int k = i < NB ? i : i - NB;
    double acc;
    if (k < NZ) acc = z[k];
    else {{
        acc = 0.0;
        for (int j = 0; j < NZ; j++) acc += GM[(k - NZ) * NZ + j] * z[j];
    }}
    return i < NB ? acc : -acc;
}}

static void row_vector(int i, double *out) {{
    int k = i < NB ? i : i - NB;
    double sg = i < NB ? 1.0 : -1.0;
    for (int j = 0; j < NZ; j++) out[j] = k < NZ ? (j == k ? sg : 0.0) : sg * GM[(k - NZ) * NZ + j];
}}

static double bound_of(const {ident}_t *c, int i) {{
    return i < NB ? c->lb[i] : -c->ub[i - NB];
}}

static void hinv_times(const double *a, double *out) {{
    for (int i = 0; i < NZ; i++) {{
        double acc = 0.0;
        for (int j = 0; j < NZ; j++) acc += HINV[i * NZ + j] * a[j];
        out[i] = acc;
    }}
}}

/* solve the q x q system sys r = rhs (in r) by Gaussian elimination with partial pivoting */
static int solve_small(double *a, double *r, int q) {{
    for (int k = 0; k < q; k++) {{
        int p = k;
        for (int i = k + 1; i < q; i++) if (fabs(a[i * q + k]) > fabs(a[p * q + k])) p = i;
        if (a[p * q + k] == 0.0) return -1;
        if (p != k) {{
            for (int j = 0; j < q; j++) {{ double t = a[k * q + j]; a[k * q + j] = a[p * q + j]; a[p * q + j] = t; }}
            double t = r[k]; r[k] = r[p]; r[p] = t;
        }}
        for (int i = k + 1; i < q; i++) {{
            double f = a[i * q + k] / a[k * q + k];
            for (int j = k; j < q; j++) a[i * q + j] -= f * a[k * q + j];
            r[i] -= f * r[k];
        }}
    }}
    for (int k = q - 1; k >= 0; k--) {{
        double acc = r[k];
        for (int j = k + 1; j < q; j++) acc -= a[k * q + j] * r[j];
        r[k] = acc / a[k * q + k];
    }}
    return 0;
}}

static void drop(int *active, double *mult, int *q, int k) {{
    for (int i = k; i < *q - 1; i++) {{ active[i] = active[i + 1]; mult[i] = mult[i + 1]; }}
    (*q)--;
}}

/* Goldfarb-Idnani dual active set, the steps of controllers.qp.NumpyQPSolver; returns 1, -1 or -2 */
static int qp_solve({ident}_t *c, const double *f) {{
    double *x = c->z;
    int q = 0, it = 0;
    hinv_times(f, x);
    for (int i = 0; i < NZ; i++) x[i] = -x[i];
    for (;;) {{
        int p = -1;
        double best = 0.0;
        for (int i = 0; i < NCON; i++) {{
            double b = bound_of(c, i);
            double s;
            if (fabs(b) >= BIGV) s = BIGV;
            else s = row_dot(i, x) - b;
            for (int a = 0; a < q; a++) if (c->active[a] == i) s = 0.0;
            double tol = TOL * (1.0 + (fabs(b) >= BIGV ? 0.0 : fabs(b)));
            double sc = (s + tol) / ROWN[i < NB ? i : i - NB];
            if (p < 0 || sc < best) {{ best = sc; p = i; }}
        }}
        if (best >= 0.0) {{ c->iterations = it; return 1; }}
        double *cp = c->cp, *hc = c->hc, *s = c->s, *r = c->r;
        row_vector(p, cp);
        double bp = bound_of(c, p);
        double u_plus = 0.0;
        for (;;) {{
            if (++it > MAX_ITER) {{ c->iterations = it; return -2; }}
            hinv_times(cp, hc);
            for (int i = 0; i < NZ; i++) s[i] = hc[i];
            if (q > 0) {{
                double col[NZ];
                for (int a = 0; a < q; a++) {{
                    row_vector(c->active[a], col);
                    hinv_times(col, c->hn + a * NZ);  /* column a of HN = H^-1 N */
                }}
                for (int a = 0; a < q; a++) {{
                    row_vector(c->active[a], col);
                    for (int b2 = 0; b2 < q; b2++) {{
                        double acc = 0.0;
                        for (int i = 0; i < NZ; i++) acc += col[i] * c->hn[b2 * NZ + i];
                        c->sys[a * q + b2] = acc;  /* N' H^-1 N */
                    }}
                    double acc = 0.0;
                    for (int i = 0; i < NZ; i++) acc += c->hn[a * NZ + i] * cp[i];
                    r[a] = acc;  /* (H^-1 N)' c_p */
                }}
                if (solve_small(c->sys, r, q)) {{ c->iterations = it; return -3; }}
                for (int a = 0; a < q; a++)
                    for (int i = 0; i < NZ; i++) s[i] -= c->hn[a * NZ + i] * r[a];
            }}
            double zc = 0.0, hcc = 0.0, cx = 0.0;
            for (int i = 0; i < NZ; i++) {{ zc += s[i] * cp[i]; hcc += hc[i] * cp[i]; cx += cp[i] * x[i]; }}
            double t2 = zc > 1e-12 * (hcc > 1e-300 ? hcc : 1e-300) ? -(cx - bp) / zc : INFINITY;
            double t1 = INFINITY;
            int k = -1;
            for (int a = 0; a < q; a++) {{
                if (r[a] > 1e-14) {{
                    double ratio = c->mult[a] / r[a];
                    if (k < 0 || ratio < t1) {{ t1 = ratio; k = a; }}
                }}
            }}
            if (isinf(t1) && isinf(t2)) {{ c->iterations = it; return -1; }}
            if (isinf(t2)) {{
                for (int a = 0; a < q; a++) c->mult[a] -= t1 * r[a];
                u_plus += t1;
                drop(c->active, c->mult, &q, k);
                continue;
            }}
            double t = t1 < t2 ? t1 : t2;
            for (int i = 0; i < NZ; i++) x[i] += t * s[i];
            for (int a = 0; a < q; a++) c->mult[a] -= t * r[a];
            u_plus += t;
            if (t2 <= t1) {{
                c->active[q] = p;
                c->mult[q] = u_plus;
                q++;
                break;
            }}
            drop(c->active, c->mult, &q, k);
        }}
    }}
}}

int {ident}_step({ident}_t *c, const double *y, const double *R, const double *D, const double *Ut,
                 const double *u_min, const double *u_max, double *u) {{
    double *w = c->w, *v = c->v;
    for (int i = 0; i < N; i++) w[i] = c->x_pred[i];
    for (int i = 0; i < NYM; i++) w[N + i] = y[i];
    for (int j = 0; j < NU; j++) w[OFF_U + j] = c->u_prev[j];
    for (int i = 0; i < NPH * NMD; i++) w[OFF_D + i] = D ? D[i] : 0.0;
    for (int i = 0; i < NPH * NY; i++) w[OFF_R + i] = R[i];
    for (int i = 0; i < NPH * NU; i++) w[OFF_T + i] = Ut ? Ut[i] : UTGT[i];
    w[NW - 1] = 1.0;
    for (int r0 = 0; r0 < NV; r0++) {{  /* v = Mo w, Mo in compressed rows */
        double acc = 0.0;
        for (int e = MO_ROW[r0]; e < MO_ROW[r0 + 1]; e++) acc += MO_VAL[e] * w[MO_COL[e]];
        v[r0] = acc;
    }}
    for (int i = 0; i < NZ; i++) {{ c->lb[i] = LBX[i]; c->ub[i] = UBX[i]; }}
    for (int i = NZ; i < NB; i++) {{ c->lb[i] = -BIGV; c->ub[i] = BIGV; }}
    double *lbl = c->lb + NZ, *ubl = c->ub + NZ;
    for (int i = 0; i < NCL; i++) {{
        int j = i % NU;
        double lo = u_min ? u_min[j] - c->u_prev[j] : v[V_LO + i];
        double hi = u_max ? u_max[j] - c->u_prev[j] : v[V_HI + i];
        lbl[i] = lo < CUM[i] ? lo : CUM[i];
        ubl[i] = hi > -CUM[i] ? hi : -CUM[i];
    }}
    for (int i = 0; i < NSU; i++) c->ub[NZ + NCL + i] = v[V_UB + i];
    for (int i = 0; i < NSL; i++) c->lb[NZ + NCL + NSU + i] = v[V_LB + i];
    int status = qp_solve(c, v + V_F);
    for (int j = 0; j < NU; j++) {{
        double du = status == 1 ? c->z[j] : 0.0;
        if (du < lbl[j]) du = lbl[j];
        if (du > ubl[j]) du = ubl[j];
        u[j] = c->u_prev[j] + du;
        c->u_prev[j] = u[j];
    }}
    for (int i = 0; i < N; i++) {{
        c->x_hat[i] = v[i];
        double acc = v[V_X + i];
        for (int j = 0; j < NU; j++) acc += BA[i * NU + j] * u[j];
        c->x_pred[i] = acc;
    }}
    return status;
}}
"""


def replay_harness(ident: str) -> str:
    """A C ``main`` that replays ``test_vectors.txt`` (from :func:`write_test_vectors`) through
    ``<id>_step`` and prints the largest relative error of ``u`` and ``x_pred``.

    ``replay FILE`` starts every sample from the recorded state (per-sample errors);
    ``replay FILE --closed-loop`` lets the C controller carry its own state through the run;
    ``replay FILE --time`` also times every recorded sample, from its recorded state, 200 times
    (median and 99th percentile of one step).
    """
    up = ident.upper()
    return f"""/* Replays test vectors recorded from the Python controller (bondshift export.controller). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "{ident}.h"

#define MAX_SAMPLES 4096
#define REPEATS 200

static int compare(const void *a, const void *b) {{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}}

static double now(void) {{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}}

/* every recorded sample REPEATS times from its recorded state: median and p99 of one step [us] */
static void timing({ident}_t *ctl, int n, double (*xs)[{up}_N], double (*us)[{up}_NU], double (*ys)[{up}_NYM],
                   double (*Rs)[{up}_NP * {up}_NY], double (*Ds)[{up}_NP * {up}_NMD + 1], double (*los)[{up}_NU],
                   double (*his)[{up}_NU], int bounds) {{
    static double t[MAX_SAMPLES * REPEATS];
    double u[{up}_NU];
    int m = 0;
    for (int r = 0; r < REPEATS; r++)
        for (int k = 0; k < n; k++) {{
            memcpy(ctl->x_pred, xs[k], sizeof ctl->x_pred);
            memcpy(ctl->u_prev, us[k], sizeof ctl->u_prev);
            double t0 = now();
            {ident}_step(ctl, ys[k], Rs[k], Ds[k], NULL, bounds ? los[k] : NULL, bounds ? his[k] : NULL, u);
            t[m++] = now() - t0;
        }}
    qsort(t, m, sizeof t[0], compare);
    printf("C step: median %.2f us, p99 %.2f us over %d steps\\n", 1e6 * t[m / 2], 1e6 * t[(int)(0.99 * m)], m);
}}

static int read(FILE *fh, double *a, int n) {{
    for (int i = 0; i < n; i++) if (fscanf(fh, "%lf", &a[i]) != 1) return 1;
    return 0;
}}

static double rel(double got, double want) {{
    return fabs(got - want) / (fabs(want) > 1.0 ? fabs(want) : 1.0);
}}

int main(int argc, char **argv) {{
    FILE *fh = fopen(argc > 1 ? argv[1] : "test_vectors.txt", "r");
    int resync = !(argc > 2 && strcmp(argv[2], "--closed-loop") == 0);
    int timed = argc > 2 && strcmp(argv[2], "--time") == 0;
    static double xs[MAX_SAMPLES][{up}_N], us[MAX_SAMPLES][{up}_NU], ys[MAX_SAMPLES][{up}_NYM];
    static double Rs[MAX_SAMPLES][{up}_NP * {up}_NY], Ds[MAX_SAMPLES][{up}_NP * {up}_NMD + 1];
    static double los[MAX_SAMPLES][{up}_NU], his[MAX_SAMPLES][{up}_NU];
    if (!fh) {{ perror("test vectors"); return 2; }}
    static {ident}_t ctl;
    double x0[{up}_N], u0[{up}_NU];
    int samples, bounds, fallbacks = 0;
    if (fscanf(fh, "%d %d", &samples, &bounds) != 2 || read(fh, x0, {up}_N) || read(fh, u0, {up}_NU)) return 2;
    {ident}_init(&ctl, x0, u0);
    double worst = 0.0;
    for (int k = 0; k < samples; k++) {{
        double y[{up}_NYM], R[{up}_NP * {up}_NY], D[{up}_NP * {up}_NMD + 1], u_ref[{up}_NU], x_ref[{up}_N];
        double st, u[{up}_NU], lo[{up}_NU], hi[{up}_NU];
        if (read(fh, y, {up}_NYM) || read(fh, R, {up}_NP * {up}_NY) || read(fh, D, {up}_NP * {up}_NMD)
            || (bounds && (read(fh, lo, {up}_NU) || read(fh, hi, {up}_NU)))
            || read(fh, &st, 1) || read(fh, u_ref, {up}_NU) || read(fh, x_ref, {up}_N)) return 2;
        if (k < MAX_SAMPLES) {{  /* kept for --time */
            memcpy(xs[k], ctl.x_pred, sizeof xs[k]);
            memcpy(us[k], ctl.u_prev, sizeof us[k]);
            memcpy(ys[k], y, sizeof ys[k]);
            memcpy(Rs[k], R, sizeof Rs[k]);
            memcpy(Ds[k], D, sizeof Ds[k]);
            memcpy(los[k], lo, sizeof los[k]);
            memcpy(his[k], hi, sizeof his[k]);
        }}
        int status = {ident}_step(&ctl, y, R, D, NULL, bounds ? lo : NULL, bounds ? hi : NULL, u);
        if ((status == 1) != ((int)st == 1)) {{
            printf("sample %d: status %d, Python %d\\n", k, status, (int)st);
            return 1;
        }}
        if (status != 1) fallbacks++;  /* Python's fallback controller acted: its MV is not the C's */
        else for (int j = 0; j < {up}_NU; j++) worst = fmax(worst, rel(u[j], u_ref[j]));
        for (int i = 0; i < {up}_N && status == 1; i++) worst = fmax(worst, rel(ctl.x_pred[i], x_ref[i]));
        if (resync) {{  /* start the next sample from Python's state: per-sample errors, not accumulated */
            for (int j = 0; j < {up}_NU; j++) ctl.u_prev[j] = u_ref[j];
            for (int i = 0; i < {up}_N; i++) ctl.x_pred[i] = x_ref[i];
        }}
    }}
    printf("%d samples, max relative error %.3e, %d failed QPs\\n", samples, worst, fallbacks);
    if (timed) timing(&ctl, samples < MAX_SAMPLES ? samples : MAX_SAMPLES, xs, us, ys, Rs, Ds, los, his, bounds);
    return 0;
}}
"""


def write_test_vectors(path: str | os.PathLike, x_pred0: Sequence[float], u_prev0: Sequence[float],
                       samples: Sequence[dict]) -> Path:
    """Write recorded samples for :func:`replay_harness`.

    Parameters
    ----------
    path
        The text file.
    x_pred0, u_prev0
        The controller's state before the first sample (``ctl.observer._x``, ``ctl.mpc.u_prev``).
    samples
        Per sample: ``y``, ``R`` (``Np x ny``), ``D`` (``Np x nmd``), optionally ``u_min`` and
        ``u_max`` (this sample's MV bounds; all samples or none), ``status`` (1 optimal), ``u`` and
        ``x_pred`` (the observer prediction after the sample).

    Raises
    ------
    ExportError
        When some samples have bounds and others not.
    """
    def line(values) -> str:
        return " ".join(repr(float(v)) for v in np.asarray(values, dtype=float).ravel())

    has = {("u_min" in s) and ("u_max" in s) for s in samples}
    if len(has) > 1:
        raise ExportError("test vectors: give u_min and u_max for every sample or for none")
    bounds = bool(has and has.pop())
    out = [f"{len(samples)} {int(bounds)}", line(x_pred0), line(u_prev0)]
    for s in samples:
        out += [line(s["y"]), line(s["R"]), line(s["D"])]
        if bounds:
            out += [line(s["u_min"]), line(s["u_max"])]
        out += [str(int(s["status"])), line(s["u"]), line(s["x_pred"])]
    path = Path(path)
    path.write_text("\n".join(out) + "\n")
    return path


def export_controller(ctl, folder: str | os.PathLike, *, identifier: str = "mpc", force: bool = False,
                      with_harness: bool = True) -> Path:
    """Write the C of ``ctl`` (an :class:`~controllers.mpc.OffsetFreeMPC`) into ``folder``.

    Parameters
    ----------
    ctl
        The built controller (its numbers are frozen into the C).
    folder
        The folder to create (an existing empty one is accepted).
    identifier
        C prefix of the API (sanitised).
    force
        Replace an existing non-empty folder.
    with_harness
        Also write ``replay.c`` (:func:`replay_harness`).

    Raises
    ------
    TargetExistsError, InvalidIdentifierError, ExportError
        An existing folder without ``force``, a bad identifier, not an OffsetFreeMPC.
    """
    ident = c_identifier(identifier, "controller identifier")
    folder = Path(folder)
    check_target(folder, force, folder=True)
    data = controller_data(ctl)
    with staging_folder(folder) as tmp:
        built = tmp / folder.name
        built.mkdir()
        (built / f"{ident}.h").write_text(controller_header(ident, data))
        (built / f"{ident}.c").write_text(controller_source(ident, data))
        if with_harness:
            (built / "replay.c").write_text(replay_harness(ident))
        replace_folder(built, folder)
    return folder
