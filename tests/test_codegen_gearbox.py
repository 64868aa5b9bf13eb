"""The 7-speed gearbox: generated functions (SX and compiled) against sympy in every lock combination.

Skipped until ``gearbox_models.seven_speed()`` exists.  Lock combinations that do not
derive (causal conflicts, or redundant locks whose reaction torques are not unique) are
skipped; all others are generated once and compiled into one shared library (cached).
"""

from __future__ import annotations

import importlib

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from bondgraph import AlgebraicLoopError, CausalityError

SHIFT_ELEMENTS = ("Cl1", "Cl2", "Cl3", "Cl4", "Br1", "Br2")
RTOL = 1e-12


def _seven_speed():
    """``gearbox_models.seven_speed`` (the function, or the function of that submodule), else None."""
    try:
        factory = getattr(importlib.import_module("gearbox_models"), "seven_speed", None)
        if not callable(factory):  # not exported (yet): look in the submodule
            factory = getattr(importlib.import_module("gearbox_models.seven_speed"), "seven_speed", None)
    except ImportError:
        return None
    return factory if callable(factory) else None


SEVEN_SPEED = _seven_speed()
pytestmark = pytest.mark.skipif(SEVEN_SPEED is None, reason="gearbox_models.seven_speed() does not exist yet")

OUTPUTS = {f"tau_{n}": f"e({n})" for n in SHIFT_ELEMENTS} | {f"w_slip_{n}": f"f({n})" for n in SHIFT_ELEMENTS}


@pytest.fixture(scope="module")
def generated():
    from codegen import ModelLibrary

    graph = SEVEN_SPEED()
    assert {s.name for s in graph.switched} == set(SHIFT_ELEMENTS)
    lib = ModelLibrary(graph, outputs=OUTPUTS)
    modes, skipped = [], []
    for mode in lib.modes():
        try:
            graph.derive(dict(mode))
        except (CausalityError, AlgebraicLoopError):
            skipped.append(mode)
            continue
        modes.append(mode)
    compiled = lib.precompile(modes)
    return graph, lib, modes, skipped, compiled


def _reference(model, outputs):
    """sympy, lambdified: ``(x, u, p) -> (xdot, y)`` solving ``M xdot = f`` numerically.

    (``model.rhs`` would simplify ``M^-1 f`` symbolically, which is slow for the gearbox and
    not what is under test.)
    """
    from codegen.outputs import resolve_output

    args = (model.states, model.inputs, model.parameters)
    mass = sp.lambdify(args, model.mass_matrix, "numpy")
    forcing = sp.lambdify(args, list(model.forcing), "numpy")
    exprs = [resolve_output(model, n, s) for n, s in outputs.items()]  # in x, u, p and xdot
    out = sp.lambdify((*args, model.state_derivatives), exprs, "numpy")

    def evaluate(x, u, p):
        M = np.array(mass(x, u, p), dtype=float).reshape(model.n_states, model.n_states)
        xdot = np.linalg.solve(M, np.array(forcing(x, u, p), dtype=float).reshape(-1))
        return xdot, np.array(out(x, u, p, xdot), dtype=float).reshape(-1)

    return evaluate


def _num(v):
    return np.array(ca.DM(v).full(), dtype=float).reshape(-1)


def _close(got, expected):
    scale = max(1.0, float(np.max(np.abs(expected)))) if np.size(expected) else 1.0
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=RTOL * scale)


def test_every_lock_combination_that_derives_agrees_with_sympy(generated):
    graph, lib, modes, skipped, compiled = generated
    assert len(modes) + len(skipped) == 2 ** len(SHIFT_ELEMENTS)
    assert modes, "no lock combination derives"
    rng = np.random.default_rng(5)
    for mode in modes:
        model = graph.derive(dict(mode))
        reference = _reference(model, OUTPUTS)
        sx = lib.functions(mode)
        assert sx.input_names == lib.input_names and sx.output_names == tuple(OUTPUTS)
        for _ in range(2):
            x = rng.uniform(-100, 100, model.n_states)
            u_full = rng.uniform(-200, 200, len(lib.input_names))
            p = rng.uniform(0.5, 2.0, len(model.parameters))
            u = [u_full[lib.input_names.index(s.name)] for s in model.inputs]
            p_lib = [dict(zip((s.name for s in model.parameters), p, strict=True))[n] for n in sx.parameter_names]
            expected_f, expected_y = reference(x, u, p)
            for fns in (sx, compiled[mode]):
                _close(_num(fns.dynamics(x, u_full, p_lib)), expected_f)
                _close(_num(fns.outputs(x, u_full, p_lib)), expected_y)


def test_locked_elements_have_zero_slip_and_linear_modes_have_state_space(generated):
    _, _, modes, _, compiled = generated
    rng = np.random.default_rng(9)
    for mode in modes:
        fns = compiled[mode]
        assert fns.compiled and fns.is_linear
        x = rng.uniform(-100, 100, fns.n_states)
        u = rng.uniform(-200, 200, fns.n_inputs)
        p = rng.uniform(0.5, 2.0, fns.n_parameters)
        y = dict(zip(fns.output_names, _num(fns.outputs(x, u, p)), strict=True))
        for el, m in mode:
            if m == "locked":
                assert y[f"w_slip_{el}"] == pytest.approx(0.0, abs=1e-9)
        A, B, _, _ = fns.continuous(p)
        assert A.shape == (fns.n_states, fns.n_states) and B.shape == (fns.n_states, fns.n_inputs)
