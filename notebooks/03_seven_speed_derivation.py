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
# # 3. The 7-speed gearbox, derived
#
# The gearbox of the thesis: a simple planetary set 3 (ring `R3` = input, sun `S3`
# grounded, carrier `C3`) and a Ravigneaux set (suns `S1`, `S2`, carrier `C2`, ring `R2` =
# output), four clutches `Cl1..Cl4` and two brakes `Br1`, `Br2`.  `gearbox_models.seven_speed`
# assembles it from the components of notebook 2; nothing of the thesis' matrices is typed
# into the model.
#
# Here the thesis' matrices **are** typed in, as the reference: the derived `A`, `B`, `U` of
# `A dx/dt = B tau`, `w_rel = U x` must equal them symbolically.  Then the gear ratios
# against the ratios the thesis quotes, with the least-squares fit of `h1, h2, h3`, and the
# classification of all 2^6 = 64 lock combinations.

# %%
import itertools
import time
from collections import Counter

import sympy as sp

from bondshift.display import show_math
from gearbox_models.fit import fit_ratios, fit_tooth_counts
from gearbox_models.modes import analyse_mode, default_gearbox, slip_speed_names, slip_speed_outputs
from gearbox_models.parameters import DEFAULT_GEARBOX
from gearbox_models.quoted import QUOTED_RATIOS
from gearbox_models.report import seven_speed_summary
from gearbox_models.seven_speed import SHIFT_ELEMENTS, SHIFT_TABLE, inertia_element
from gearbox_models.shift_table import analyse_gear

GEARS = tuple(SHIFT_TABLE)


# %% [markdown]
# ## 3.1 Causality: three states, three inertias in derivative causality

# %%
t0 = time.perf_counter()
gearbox = default_gearbox()
model = gearbox.derive()  # all six shift elements slipping
print(f"derived in {time.perf_counter() - t0:.2f} s")
print(model)
causality = dict(model.causal_graph.storage_causality)
assert {n for n, c in causality.items() if c == "integral"} == {inertia_element(m) for m in ("R3", "C2", "R2")}
assert {n for n, c in causality.items() if c == "derivative"} == {inertia_element(m) for m in ("C3", "S1", "S2")}
assert [str(x) for x in model.states] == ["w_R3", "w_C2", "w_R2"]
assert [str(u) for u in model.inputs] == [f"tau_{n}" for n in SHIFT_ELEMENTS] + ["tau_out", "tau_in"]

# %% [markdown]
# ## 3.2 The thesis' matrices (the reference)
#
# With `k3 = h3/(1+h3)`, states `x = [w_R3, w_C2, w_R2]`, inputs
# `tau = [tau_Cl1, tau_Cl2, tau_Cl3, tau_Cl4, tau_Br1, tau_Br2, tau_out, tau_in]` and slip
# speeds `[w_Cl1, w_Cl2, w_Cl3, w_Cl4, w_Br1, w_Br2, w_out, w_in]`:

# %%
h1, h2, h3 = sp.symbols("h1 h2 h3", positive=True)
I_R3, I_C3, I_C2, I_S2, I_S1, I_R2 = sp.symbols("I_R3 I_C3 I_C2 I_S2 I_S1 I_R2")
k3 = h3 / (1 + h3)

a11 = I_R3 + I_C3 * k3**2
a22 = I_C2 + I_S2 * (h2**2 + 2 * h2 + 1) + I_S1 * ((h2 / h1) ** 2 - 2 * h2 / h1 + 1)
a23 = -I_S2 * (h2**2 + h2) + I_S1 * (h2 / h1 - (h2 / h1) ** 2)
a33 = I_R2 + I_S2 * h2**2 + I_S1 * (h2 / h1) ** 2
THESIS_A = sp.Matrix([[a11, 0, 0], [0, a22, a23], [0, a23, a33]])
THESIS_B = sp.Matrix([
    [-1, -k3, -k3, 0, 0, 0, 0, 1],
    [1, 1 - h2 / h1, 1 + h2, -1, -h2 - 1, -1, 0, 0],
    [0, h2 / h1, -h2, 1, h2, 0, -1, 0],
])
THESIS_U = sp.Matrix([
    [1, -1, 0],
    [k3, h2 / h1 - 1, -h2 / h1],
    [k3, -1 - h2, h2],
    [0, 1, -1],
    [0, 1 + h2, -h2],
    [0, 1, 0],
    [0, 0, 1],
    [1, 0, 0],
])

# %% [markdown]
# ## 3.3 Derived A, B, U

# %%
A = model.mass_matrix
B = model.input_matrix
U = sp.Matrix(slip_speed_outputs(model)).jacobian(model.states)
print("A =")
sp.pprint(A, wrap_line=False)
print("B =")
sp.pprint(B, wrap_line=False)
print("U  (rows:", ", ".join(slip_speed_names()), ")")
sp.pprint(U, wrap_line=False)

# %%
assert model.forcing_state_matrix == sp.zeros(3, 3)  # no state terms in f: A dx/dt = B tau
assert sp.simplify(THESIS_A - A) == sp.zeros(3, 3)
assert sp.simplify(THESIS_B - B) == sp.zeros(3, 8)
assert sp.simplify(THESIS_U - U) == sp.zeros(8, 3)
print("A, B and U equal the thesis' matrices symbolically")

# %% [markdown]
# Power conservation: the shift elements' and the load's columns of `B` are minus the
# transposed rows of `U`, the input torque's column is the input speed's row
# (`B = [-U[0:7]^T, U[7]^T]`).

# %%
assert sp.simplify(B[:, :7] + U[:7, :].T) == sp.zeros(3, 7)
assert sp.simplify(B[:, 7] - U[7, :].T) == sp.zeros(3, 1)

# %% [markdown]
# The same matrices rendered from sympy's LaTeX (`sp.latex(A)` is the string for a report):

# %%
show_math(r"A = " + sp.latex(A))
show_math(r"B = " + sp.latex(B))
show_math(r"U = " + sp.latex(U))

# %% [markdown]
# ## 3.4 Gear ratios: derived vs the thesis' quoted ratios
#
# Each gear of the shift table locks two elements; deriving that mode leaves one degree of
# freedom, and the ratio `w_in / w_out` follows symbolically.  At the project's default
# ratios (`gearbox_models.parameters.DEFAULT_GEARBOX`):

# %%
summary = seven_speed_summary()
print(f"h1 = {DEFAULT_GEARBOX.h1}, h2 = {DEFAULT_GEARBOX.h2}, h3 = {DEFAULT_GEARBOX.h3}")
print(f"{'gear':>4}  {'locked':10s} {'ratio expression':38s} {'derived':>8} {'quoted':>7} {'residual':>9}")
for g in summary["gears"]:
    res = "" if g["residual_pct"] is None else f"{g['residual_pct']:+8.2f} %"
    print(f"{g['gear']:>4}  {'+'.join(g['locked']):10s} {g['ratio_expression']:38s} {g['ratio']:8.3f} "
          f"{g['quoted_ratio']:7.2f} {res:>9}")
ratios = {g["gear"]: g["ratio"] for g in summary["gears"]}
assert ratios["5"] == 1.0                                     # 5th is the direct gear
assert all(ratios[a] > ratios[b] for a, b in itertools.pairwise("1234567"))  # ratios fall with the gear
assert ratios["R"] < 0                                        # reverse turns the output backwards

# %% [markdown]
# The quoted ratios are not all consistent with the kinematics: with i3 = 1.71 and i7 = 0.72
# the kinematics force i6 = 0.861 and |iR| = 4.40.  The fit therefore uses gears 1, 2, 3, 4,
# 5, 7 (which can be met almost exactly) and reports the residual of every gear:

# %%
fit = fit_ratios()
print("fitted h1, h2, h3 =", tuple(round(v, 4) for v in fit.h))
print(fit.table())
assert fit.max_fitted_residual < 0.01                    # the fitted gears are met within 1 %
assert abs(fit.derived["6"] - 0.861) < 0.005             # ... which forces 6th to 0.861
assert abs(abs(fit.derived["R"]) - 4.40) < 0.02          # ... and |R| to 4.40

# %%
teeth = fit_tooth_counts(fit)
rav, set3 = teeth.teeth["rav"], teeth.teeth["set3"]
print(f"tooth counts: zs1={rav['sun1']}, zs2={rav['sun2']}, zr={rav['ring']}, zs3={set3['sun']}, zr3={set3['ring']}")
print("h from the tooth counts:", tuple(round(v, 4) for v in teeth.h))
print(teeth.fit.table())

# %% [markdown]
# ## 3.5 All 64 lock combinations
#
# Every subset of the six shift elements is derived and classified: `gear` (one degree of
# freedom, input and output turning), `free` (more than one), `input locked` / `output
# locked`, or `over-constrained` (the locks contradict each other or are redundant: a
# tie-up).

# %%
t0 = time.perf_counter()
modes = []
for k in range(len(SHIFT_ELEMENTS) + 1):
    for locked in itertools.combinations(SHIFT_ELEMENTS, k):
        modes.append(analyse_mode(locked, gearbox))
print(f"{len(modes)} modes derived and classified in {time.perf_counter() - t0:.2f} s")
assert len(modes) == 64

gear_of = {lock: g for g, lock in SHIFT_TABLE.items()}
print(f"{'locked':22s} {'kind':17s} {'dof':>3}  {'ratio':>7}  table gear")
for m in modes:
    locked = "+".join(e for e in SHIFT_ELEMENTS if e in m.locked) or "(none)"
    ratio = ""
    if m.kind == "gear":
        ratio = f"{float(m.ratio.subs(DEFAULT_GEARBOX.substitutions())):7.3f}"
    print(f"{locked:22s} {m.kind:17s} {m.dof:>3}  {ratio:>7}  {gear_of.get(m.locked, '')}")

# %%
counts = Counter(m.kind for m in modes)
print(dict(counts))
by_locked = {m.locked: m for m in modes}
for g in GEARS:  # every gear of the shift table is a gear mode, with the ratio of its analysis
    assert by_locked[SHIFT_TABLE[g]].kind == "gear", g
    assert sp.simplify(by_locked[SHIFT_TABLE[g]].ratio - analyse_gear(g).ratio) == 0
assert by_locked[frozenset()].kind == "free" and by_locked[frozenset()].dof == 3
assert all(m.kind == "over-constrained" for m in modes if len(m.locked) >= 4)
assert sum(counts.values()) == 64

# %% [markdown]
# Two gear modes are not in the shift table: `Cl2+Cl4` and `Cl3+Cl4`.  Locking `Cl4` makes
# the Ravigneaux set turn as a block, so with either `Cl2` or `Cl3` the output turns with
# carrier `C3`: both give 3rd gear's ratio `(1+h3)/h3` again, and add nothing to the sequence.

# %%
extra = [m for m in modes if m.kind == "gear" and m.locked not in gear_of]
for m in extra:
    print(sorted(m.locked), "ratio", sp.simplify(m.ratio), "=",
          round(float(m.ratio.subs(DEFAULT_GEARBOX.substitutions())), 3))
assert sorted(sorted(m.locked) for m in extra) == [["Cl2", "Cl4"], ["Cl3", "Cl4"]]
assert all(sp.simplify(m.ratio - analyse_gear("3").ratio) == 0 for m in extra)
assert counts["gear"] == len(GEARS) + len(extra)
