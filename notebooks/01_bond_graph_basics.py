# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 1. Bond-graph basics: build, assign causality, derive
#
# The pipeline of `bondgraph` is a chain of explicit transforms, each returning a new frozen
# object:
#
# `BondGraph` --`causality()`--> `CausalGraph` --`derive()`--> `Model` --`state_space()`--> `LinearStateSpace`
#
# This notebook walks it on two textbook systems built with the DSL:
#
# 1. a mass-spring-damper (two storage elements, both in integral causality: two states);
# 2. two inertias rigidly coupled by a gear (a transformer): the second inertia ends in
#    **derivative causality**, so the model has one state, not two.
#
# The `assert`s are the facts the notebook shows; the test suite runs this file.

# %%
import sympy as sp

from bondgraph import TF, Builder, C, I, OneJunction, R, Se
from bondgraph.drawing import to_dot
from bondgraph.library import mass_spring_damper, two_inertias_geared
from bondshift.display import show_math

# %% [markdown]
# ## 1.1 The mass-spring-damper
#
# A force source `F`, a 1-junction (common velocity `v`), the mass `m` (an I element), the
# spring `k` (a C element, state: its displacement `x`) and the damper `d` (an R element).
# Bonds point in the direction of positive power, from tail to head.  Parameters get
# default symbols from the element names: `I_m`, `C_k` (the compliance, 1/stiffness),
# `R_d`; the source's effort is `e_F`.

# %%
b = Builder("mass-spring-damper")
b.add(Se("F"), OneJunction("v"), I("m", state="v"), C("k", state="x"), R("d"))
b.bond("F", "v")
for element in ("m", "k", "d"):
    b.bond("v", element)
msd = b.build()  # validates the graph; every problem would be reported at once
print(msd.name, "elements:", list(msd.elements), "bonds:", [str(bd) for bd in msd.bonds])

# %% [markdown]
# ### Causality (SCAP)
#
# The sequential causality assignment procedure fixes the sources first, then gives each
# storage element its preferred integral causality and propagates through the junctions.
# At a 1-junction exactly one bond sets the flow; here it is the mass.

# %%
msd_causal = msd.causality()
print(msd_causal.describe())
print(dict(msd_causal.storage_causality))
assert dict(msd_causal.storage_causality) == {"m": "integral", "k": "integral"}
assert msd_causal.derivative_storage == ()

# %% [markdown]
# ### Derivation
#
# `derive()` gives the implicit form `M dx/dt = f(x, u)`, and every bond's effort and flow
# as an output.

# %%
msd_model = msd.derive()
print(msd_model)
for eq in msd_model.equations():
    print(eq)

# %%
v, x, e_F = sp.symbols("v x e_F")
I_m, C_k, R_d = sp.symbols("I_m C_k R_d")
assert msd_model.states == (v, x)
assert msd_model.inputs == (e_F,)
# Newton's law, written by hand, against the derived explicit form dx/dt = M^-1 f
expected_rhs = sp.Matrix([(e_F - R_d * v - x / C_k) / I_m, v])
assert sp.simplify(sp.Matrix(msd_model.rhs) - expected_rhs) == sp.zeros(2, 1)

# %% [markdown]
# The same equations rendered from sympy's LaTeX (`msd_model.latex()` is the string to paste
# into a document):

# %%
show_math(msd_model.latex())

# %% [markdown]
# The model is linear, so it has a state space `dx/dt = A x + B u`:

# %%
msd_ss = msd_model.state_space()
print("A =", msd_ss.A)
print("B =", msd_ss.B)
assert sp.simplify(msd_ss.A - sp.Matrix([[-R_d / I_m, -1 / (C_k * I_m)], [1, 0]])) == sp.zeros(2, 2)
assert sp.simplify(msd_ss.B - sp.Matrix([1 / I_m, 0])) == sp.zeros(2, 1)

# %% [markdown]
# The graph built here is the library's reference model (`bondgraph.library`):

# %%
reference = mass_spring_damper().derive()
assert sp.simplify(reference.rhs - msd_model.rhs) == sp.zeros(2, 1)

# %% [markdown]
# ## 1.2 Two inertias coupled by a gear: derivative causality
#
# A torque source drives inertia `J1`; a transformer `G` (ratio `n_G`, `w2 = n_G w1`)
# couples it to inertia `J2`.  The two speeds are not independent: once `J1` takes
# integral causality, the transformer imposes the flow on `J2`, which ends in derivative
# causality.  The derivation eliminates it: one state, and `J2` shows up reflected through
# the gear as `n_G^2 I_J2`.

# %%
b = Builder("two-inertias-geared")
b.add(Se("T"), OneJunction("w1"), I("J1", state="w1"), TF("G"), OneJunction("w2"), I("J2", state="w2"))
b.bond("T", "w1")
b.bond("w1", "J1")
b.bond("w1", "G.p1")  # a two-port's ports are named p1 (input side) and p2
b.bond("G.p2", "w2")
b.bond("w2", "J2")
geared = b.build()

geared_causal = geared.causality()
print(geared_causal.describe())
assert dict(geared_causal.storage_causality) == {"J1": "integral", "J2": "derivative"}
assert geared_causal.states == ("J1",)
assert geared_causal.derivative_storage == ("J2",)

# %%
geared_model = geared.derive()
print(geared_model)
w1, e_T, n_G, I_J1, I_J2 = sp.symbols("w1 e_T n_G I_J1 I_J2")
assert geared_model.n_states == 1  # two storage elements, one state
assert sp.simplify(geared_model.mass_matrix[0, 0] - (I_J1 + n_G**2 * I_J2)) == 0
assert sp.simplify(geared_model.forcing[0] - e_T) == 0

# %% [markdown]
# Every bond variable is still available as an output.  The eliminated inertia's speed is
# the gear relation, and its torque is what it takes to accelerate it along with `J1`:

# %%
w_J2 = geared_model.flow("J2")
tau_J2 = sp.simplify(geared_model.effort("J2"))
print("w_J2   =", w_J2)
print("tau_J2 =", tau_J2)
assert sp.simplify(w_J2 - n_G * w1) == 0
assert sp.simplify(tau_J2 - I_J2 * n_G * e_T / (I_J1 + n_G**2 * I_J2)) == 0
show_math(geared_model.latex())
assert sp.simplify(two_inertias_geared().derive().mass_matrix - geared_model.mass_matrix) == sp.zeros(1, 1)

# %% [markdown]
# ## 1.3 The drawing, with causal strokes
#
# `to_dot` turns a graph, or a causal graph, into Graphviz DOT text using only the standard
# library (render it with `dot -Tsvg`, or `bondgraph.drawing.draw(...)` when Graphviz is
# installed).  Half-arrows (`lvee`) show the power direction; a causal stroke (`tee`) sits at
# the end that *receives* the effort.  A state has a double blue border; storage in
# derivative causality is drawn dashed red.

# %%
dot = to_dot(geared_causal)
print(dot)
assert 'label="I: J2\\nderivative causality"' in dot
assert 'label="I: J1\\nstate w1"' in dot
assert 'arrowhead="teelvee"' in dot and 'arrowtail="tee"' in dot  # causal strokes at both ends
# J1 (integral causality) receives the effort from its junction: the stroke is at J1's end,
# the head.  J2 (derivative causality) imposes the effort on its junction: the stroke is at
# the junction's end of the bond, the tail.
assert geared_causal.stroke_end(geared.bonds_of("J1")[0]) == "head"
assert geared_causal.stroke_end(geared.bonds_of("J2")[0]) == "tail"

# %% [markdown]
# Without causality the drawing shows only power directions (no strokes):

# %%
plain = to_dot(geared)
assert 'arrowhead="teelvee"' not in plain and 'arrowtail="tee"' not in plain
print(plain.splitlines()[0], "...", f"({len(plain.splitlines())} lines)")
