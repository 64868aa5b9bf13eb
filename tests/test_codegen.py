"""Generated CasADi functions (SX and compiled C) against the sympy model, for every reference mode.

The SX functions of every case are compiled once for the module into one shared library in
the default cache (``$BONDSHIFT_CACHE`` or ``./.bondshift-cache``), so reruns load it.
"""

from __future__ import annotations

import itertools
import sys

import casadi as ca
import numpy as np
import pytest
import scipy.signal
import sympy as sp

import bondgraph as bg
from bondgraph import library as lib_graphs
from codegen import (
    CodegenError,
    CompilerNotFoundError,
    MissingDependencyError,
    ModelLibrary,
    NotLinearError,
    OutputSpecError,
    ParameterError,
    compile_functions,
    effort,
    flow,
    make_functions,
    zoh,
)

RTOL = 1e-12
N_POINTS = 4


# --- graphs built here -----------------------------------------------------------------------
def clutch_graph() -> bg.BondGraph:
    """Two inertias joined by a clutch on a 0-junction (slip speed = w1 - w2)."""
    b = bg.Builder("clutch")
    b.add(
        bg.Se("T"), bg.J1("w1"), bg.I("J1", state="w1"), bg.J0("c"),
        bg.Switched("Cl", {"slipping": bg.Se("Cl", effort="tau_Cl", signals=("tau_Cl",)),
                           "locked": bg.Sf("Cl", flow=0)}),
        bg.J1("w2"), bg.I("J2", state="w2"), bg.R("d2"),
    )
    b.chain("T", "w1", "J1")
    b.bond("w1", "c")
    b.bond("c", "Cl")
    b.bond("c", "w2")
    b.bond("w2", "J2")
    b.bond("w2", "d2")
    return b.build()


FRICTION = "d0*tanh(f/v0) + Piecewise((c1*f, f > 0), (c2*f**3, True)) + mu*sign(f) + Abs(f)*Max(f, 0)*Min(f, 1)"


def nonlinear_graph() -> bg.BondGraph:
    """Mass, spring and a nonlinear friction law (Piecewise, tanh, sign, Abs, Min, Max)."""
    b = bg.Builder("nonlinear-friction")
    b.add(bg.Se("F"), bg.J1("v"), bg.I("m", state="v"), bg.C("k", state="x"), bg.R("d", law=FRICTION))
    b.bond("F", "v")
    for el in ("m", "k", "d"):
        b.bond("v", el)
    return b.build()


def flow_driven_graph() -> bg.BondGraph:
    """A flow source driving an inertia in derivative causality (input derivative f_v_dot)."""
    b = bg.Builder("flow-driven")
    b.add(bg.Sf("v"), bg.J1("j"), bg.I("m"), bg.R("d"), bg.J0("z"), bg.C("k", state="x"), bg.I("m2", state="w"))
    b.chain("v", "j", "m")
    b.bond("j", "d")
    b.bond("j", "z")
    b.bond("z", "k")
    b.bond("z", "m2")
    return b.build()


GRAPHS = {
    "mass_spring_damper": lib_graphs.mass_spring_damper,
    "series_rlc": lib_graphs.series_rlc,
    "dc_motor_with_gear": lib_graphs.dc_motor_with_gear,
    "two_inertias_geared": lib_graphs.two_inertias_geared,
    "two_inertias_shaft": lib_graphs.two_inertias_shaft,
    "damped_chain_5": lambda: lib_graphs.damped_chain(5),
    "rigid_chain_5": lambda: lib_graphs.rigid_chain(5),
    "clutch": clutch_graph,
    "nonlinear_friction": nonlinear_graph,
    "flow_driven": flow_driven_graph,
}


def _modes(graph):
    sw = graph.switched
    for combo in itertools.product(*(sorted(s.modes) for s in sw)):
        yield dict(zip((s.name for s in sw), combo, strict=True))


def _case_ids():
    out = []
    for name, factory in GRAPHS.items():
        for mode in _modes(factory()):
            out.append(name + "".join(f"-{k}={v}" for k, v in mode.items()))
    return out


class Case:
    """One graph in one mode: the model, its sympy references and its generated functions."""

    def __init__(self, case_id: str):
        name, *mode_parts = case_id.split("-")
        self.graph = GRAPHS[name]()
        self.mode = dict(p.split("=") for p in mode_parts)
        self.model = self.graph.derive(self.mode)
        m = self.model
        ones = [n for n, e in m.graph.elements.items() if isinstance(e, bg.OnePort)]
        self.outputs = {f"e({n})": effort(n) for n in ones} | {f"f({n})": flow(n) for n in ones}
        self.output_exprs = [m.effort(n) for n in ones] + [m.flow(n) for n in ones]
        args = (m.states, m.inputs, m.parameters)
        self.ref_rhs = sp.lambdify(args, list(m.rhs), "numpy")
        self.ref_out = sp.lambdify(args, self.output_exprs, "numpy")
        self.fns = make_functions(m, self.outputs)

    def point(self, rng, away_from_kinks=False):
        m = self.model
        x = rng.uniform(-2, 2, m.n_states)
        if away_from_kinks and m.n_states:
            x[0] = rng.choice([-1, 1]) * rng.uniform(0.2, 0.8)  # friction kinks at v = 0 and v = 1
        return x, rng.uniform(-2, 2, len(m.inputs)), rng.uniform(0.5, 2.0, len(m.parameters))

    def reference(self, x, u, p):
        return (np.array(self.ref_rhs(x, u, p), dtype=float).reshape(-1),
                np.array(self.ref_out(x, u, p), dtype=float).reshape(-1))


CASE_IDS = _case_ids()


@pytest.fixture(scope="module")
def cases():
    return {cid: Case(cid) for cid in CASE_IDS}


@pytest.fixture(scope="module")
def compiled(cases):
    """Every case's functions compiled into one shared library (one compiler run, cached on disk)."""
    fns = [f for c in cases.values() for f in c.fns.all_functions().values()]
    lib = compile_functions(fns, name="test_codegen_cases")
    return {
        cid: c.fns.with_functions({r: lib[f.name()] for r, f in c.fns.all_functions().items()}, str(lib.path))
        for cid, c in cases.items()
    }


def assert_close(got, expected, rtol=RTOL):
    got, expected = np.asarray(got, dtype=float).reshape(-1), np.asarray(expected, dtype=float).reshape(-1)
    scale = max(1.0, float(np.max(np.abs(expected)))) if expected.size else 1.0
    np.testing.assert_allclose(got, expected, rtol=rtol, atol=rtol * scale)


def _num(v):
    return np.array(ca.DM(v).full(), dtype=float).reshape(-1)


# --- SX and compiled against sympy -----------------------------------------------------------
@pytest.mark.parametrize("cid", CASE_IDS)
def test_sx_and_compiled_agree_with_sympy(cases, compiled, cid):
    case = cases[cid]
    rng = np.random.default_rng(7)
    for _ in range(N_POINTS):
        x, u, p = case.point(rng, away_from_kinks=True)
        ref_xdot, ref_y = case.reference(x, u, p)
        args = [x, u] + ([p] if len(p) else [])
        assert compiled[cid].dynamics.class_name() == "External" and compiled[cid].compiled
        for fns in (case.fns, compiled[cid]):
            assert_close(_num(fns.dynamics(*args)), ref_xdot)
            assert_close(_num(fns.outputs(*args)), ref_y)


@pytest.mark.parametrize("cid", CASE_IDS)
def test_jacobians_match_finite_differences(cases, cid):
    case = cases[cid]
    fns = case.fns
    rng = np.random.default_rng(3)
    x, u, p = case.point(rng, away_from_kinks=True)
    args = [p] if len(p) else []
    jx, ju, hx, hu = fns.linearize(x, u, p if len(p) else None)

    def f(xx, uu):
        return np.concatenate([_num(fns.dynamics(xx, uu, *args)), _num(fns.outputs(xx, uu, *args))])

    h = 1e-6
    num_x = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(len(x))]) if len(x) else None
    num_u = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(len(u))])
    if num_x is not None:
        np.testing.assert_allclose(np.vstack([jx, hx]), num_x, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.vstack([ju, hu]), num_u, rtol=1e-6, atol=1e-6)


def test_frozen_parameters_match_symbolic_ones(cases):
    case = cases["two_inertias_shaft"]
    values = {"C_k": 0.5, "I_J1": 2.0, "I_J2": 3.0, "R_d": 0.25}
    frozen = make_functions(case.model, case.outputs, parameters=values)
    partial = make_functions(case.model, case.outputs, parameters={"C_k": 0.5, "R_d": 0.25})
    assert frozen.parameter_names == () and partial.parameter_names == ("I_J1", "I_J2")
    x, u = np.array([0.3, -0.2, 1.1]), np.array([0.7])
    full = case.fns.dynamics(x, u, [values[n] for n in case.fns.parameter_names])
    assert_close(_num(frozen.dynamics(x, u)), _num(full))
    assert_close(_num(partial.dynamics(x, u, partial.parameter_vector({"I_J1": 2.0, "I_J2": 3.0}))), _num(full))
    assert frozen.dynamics.name_in() == ["x", "u"] and case.fns.dynamics.name_in() == ["x", "u", "p"]


def test_clutch_reaction_torque_and_slip_speed_by_hand(cases):
    locked = cases["clutch-Cl=locked"].fns
    slipping = cases["clutch-Cl=slipping"].fns
    assert locked.state_names == ("w1",) and slipping.state_names == ("w1", "w2")
    assert locked.state_elements == ("J1",)
    pv = {"I_J1": 2.0, "I_J2": 3.0, "R_d2": 0.5}
    w, T = 1.5, 4.0
    y = dict(zip(locked.output_names, _num(locked.outputs([w], [T], locked.parameter_vector(pv))), strict=True))
    acc = (T - pv["R_d2"] * w) / (pv["I_J1"] + pv["I_J2"])
    assert y["f(Cl)"] == 0.0
    assert y["e(Cl)"] == pytest.approx(pv["I_J2"] * acc + pv["R_d2"] * w, rel=1e-12)  # reaction torque
    y = dict(zip(slipping.output_names,
                 _num(slipping.outputs([w, 0.5], [T, 1.25], slipping.parameter_vector(pv))), strict=True))
    assert y["f(Cl)"] == pytest.approx(1.0) and y["e(Cl)"] == 1.25


def test_rigid_chain_1000_derives_and_translates():
    n = 1000
    model = lib_graphs.rigid_chain(n).derive()
    fns = make_functions(model, ["f(J0)", "e(T)"], jacobians=False)
    rng = np.random.default_rng(0)
    J = rng.uniform(0.5, 1.5, n)
    ratios = rng.uniform(0.99, 1.0, n)
    values = {f"I_J{k}": J[k] for k in range(n)} | {f"n_G{k}": ratios[k] for k in range(1, n)}
    acc = J[-1]
    for k in range(n - 2, -1, -1):
        acc = J[k] + ratios[k + 1] ** 2 * acc
    xdot = _num(fns.dynamics([0.3], [2.0], fns.parameter_vector(values)))
    assert xdot[0] == pytest.approx(2.0 / acc, rel=1e-11)


# --- linear forms --------------------------------------------------------------------------
LINEAR = [c for c in CASE_IDS if not c.startswith("nonlinear")]


@pytest.mark.parametrize("cid", LINEAR)
def test_state_space_and_zoh_match_sympy_and_scipy(cases, cid):
    case = cases[cid]
    fns = case.fns
    assert fns.is_linear and case.model.is_linear
    rng = np.random.default_rng(11)
    p = rng.uniform(0.5, 2.0, fns.n_parameters)
    A, B, C, D = fns.continuous(p)
    ss = case.model.state_space(dict(zip(case.outputs, case.output_exprs, strict=True)))
    ref = ss.numeric(dict(zip(fns.parameter_names, p, strict=True)))
    for got, exp in zip((A, B, C, D), ref, strict=True):
        assert got.shape == exp.shape
        assert_close(got, exp)
    dt = 0.01
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), dt, method="zoh")
    for got, exp in zip(fns.discrete(dt, p), (Ad, Bd, Cd, Dd), strict=True):
        assert_close(got, exp)


def test_nonlinear_model_has_no_state_space(cases):
    fns = cases["nonlinear_friction"].fns
    assert not fns.is_linear and fns.state_space is None
    with pytest.raises(NotLinearError, match="linearize"):
        fns.continuous([1.0] * fns.n_parameters)


def test_zoh_rejects_bad_sample_times():
    for dt in (0.0, -1.0, float("nan"), "x"):
        with pytest.raises(CodegenError, match="sample time"):
            zoh(np.eye(1), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)), dt)


def test_to_control_names_signals(cases):
    control = pytest.importorskip("control")
    fns = cases["two_inertias_shaft"].fns
    p = [0.5, 2.0, 3.0, 0.25]
    sys_c = fns.to_control(p=p)
    assert isinstance(sys_c, control.StateSpace)
    assert sys_c.state_labels == list(fns.state_names)
    assert sys_c.input_labels == list(fns.input_names) and sys_c.output_labels == list(fns.output_names)
    np.testing.assert_allclose(sys_c.A, fns.continuous(p)[0])
    sys_d = fns.to_control(dt=0.01, p=p)
    assert sys_d.dt == 0.01
    np.testing.assert_allclose(sys_d.A, fns.discrete(0.01, p)[0])


def test_missing_control_raises_typed_error(cases, monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(MissingDependencyError, match="pip install control") as info:
        cases["mass_spring_damper"].fns.to_control(p=[1.0, 1.0, 1.0])
    assert isinstance(info.value, ValueError) and isinstance(info.value, ImportError)


# --- errors ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "spec, match",
    [("e(nope)", "has no element 'nope'"), ("f[zz]", "has no bond 'zz'"), ("e(v)", "not a one-port"),
     ("bogus", "neither"), (3.5j, "not an output spec")],
)
def test_output_spec_errors(spec, match):
    model = lib_graphs.mass_spring_damper().derive()
    with pytest.raises(OutputSpecError, match=match):
        make_functions(model, {"y": spec})


def test_parameter_errors():
    model = lib_graphs.mass_spring_damper().derive()
    with pytest.raises(ParameterError, match="not parameters"):
        make_functions(model, parameters={"I_nope": 1.0})
    with pytest.raises(ParameterError, match="not a number"):
        make_functions(model, parameters={"I_m": "heavy"})
    fns = make_functions(model)
    with pytest.raises(ParameterError, match="no value"):
        fns.parameter_vector({"I_m": 1.0})


# --- the model library -----------------------------------------------------------------------
def test_library_per_mode_functions_and_cache(tmp_path):
    lib = ModelLibrary(clutch_graph(), outputs={"tau_Cl": "e(Cl)", "w_slip": "f(Cl)", "w2": "f(J2)"},
                       parameters={"I_J1": 2.0, "I_J2": 3.0}, cache_dir=tmp_path)
    assert lib.input_names == ("e_T", "tau_Cl") and lib.parameter_names == ("R_d2",)
    locked = lib.functions({"Cl": "locked"})
    assert lib.functions((("Cl", "locked"),)) is locked
    slipping = lib.functions()  # default mode: slipping (the first declared)
    assert slipping.mode == (("Cl", "slipping"),)
    for fns in (locked, slipping):
        assert fns.input_names == lib.input_names and fns.output_names == ("tau_Cl", "w_slip", "w2")
        assert fns.parameter_names == ("R_d2",)
    assert locked.n_states == 1 and slipping.n_states == 2
    c_locked = lib.functions({"Cl": "locked"}, compiled=True)
    assert c_locked.compiled and lib.functions({"Cl": "locked"}, compiled=True) is c_locked
    args = ([0.4], [1.0, 99.0], [0.1])  # tau_Cl is ignored while locked
    assert_close(_num(c_locked.outputs(*args)), _num(locked.outputs(*args)))
    both = lib.precompile()
    assert set(both) == set(lib.modes()) and len({f.library_path for f in both.values()}) <= 2
    with pytest.raises(bg.ModeError):
        lib.functions({"Cl": "welded"})
    with pytest.raises(ParameterError):
        ModelLibrary(clutch_graph(), parameters={"I_J9": 1.0})


# --- compiled path -----------------------------------------------------------------------------
def test_compiled_cache_by_source_hash(cases, tmp_path):
    fns = make_functions(cases["mass_spring_damper"].model, parameters={"I_m": 1.0, "C_k": 0.5, "R_d": 0.1})
    first = compile_functions(list(fns.all_functions().values()), name="msd", cache_dir=tmp_path)
    again = compile_functions(list(fns.all_functions().values()), name="msd", cache_dir=tmp_path)
    assert not first.cached and again.cached and first.path == again.path
    assert first.source_hash in first.path.name and first.path.with_suffix(".c").exists()
    other = make_functions(cases["mass_spring_damper"].model, parameters={"I_m": 2.0, "C_k": 0.5, "R_d": 0.1})
    third = compile_functions(list(other.all_functions().values()), name="msd", cache_dir=tmp_path)
    assert third.source_hash != first.source_hash
    f = again["mass_spring_damper_dynamics"]
    batched = f.map(64)
    out = np.array(batched(np.tile([[1.0], [0.0]], 64), np.ones((1, 64))).full())
    assert out.shape == (2, 64) and out[0, 0] == pytest.approx(0.9)


def test_missing_compiler_is_a_typed_error_and_sx_still_works(cases, tmp_path, monkeypatch):
    fns = make_functions(cases["series_rlc"].model, parameters={"C_C": 1.0, "I_L": 1.0, "R_R": 1.0})
    with pytest.raises(CompilerNotFoundError, match="compiled=False"):
        fns.compile(cache_dir=tmp_path, compiler="no-such-cc-bondshift")
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(CompilerNotFoundError) as info:
        fns.compile(cache_dir=tmp_path / "other")
    assert isinstance(info.value, ValueError)
    assert _num(fns.dynamics([1.0, 0.0], [1.0]))[0] == pytest.approx(0.0)
