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
# # 2. Planetary gear sets: Willis relations and torque relations, derived
#
# The gearbox is assembled from two components of `gearbox_models.planetary`:
#
# * `simple_planetary(h)`: sun `S`, ring `R`, carrier `C`, with `h = z_r / z_s`;
# * `ravigneaux(h1, h2)`: suns `S1`, `S2`, common carrier `C`, common ring `R`, with
#   `h1 = z_s1 / z_s2` and `h2 = z_r / z_s2`.
#
# Each member is a 1-junction (one speed) with an optional inertia; the meshes are
# transformer structures.  Nothing below is typed into the model: the speed and torque
# relations come out of causality and derivation, and are compared with the relations the
# thesis uses to build its model (eq. 3.11-3.15, as restated in the project's digest of the
# thesis):
#
# | set | relation |
# |---|---|
# | simple | $\omega_c = (\omega_s + h\,\omega_r)/(1+h)$ |
# | simple | $T_s = T_r/h$, $\quad T_c = -T_r\,(1/h + 1)$ |
# | Ravigneaux | $\omega_{s2} = (1+h_2)\,\omega_c - h_2\,\omega_r$ |
# | Ravigneaux | $\omega_{s1} = (1 - h_2/h_1)\,\omega_c + (h_2/h_1)\,\omega_r$ |
# | Ravigneaux | $T_{s2} = T_r/h_2 + T_{s1}/h_1$ |
#
# Torques $T$ are those applied *to* the set at a member (so they sum to zero on a massless
# set).

# %%
import sympy as sp

from bondgraph import Builder, I, Se, Sf
from gearbox_models.planetary import ravigneaux, simple_planetary

h, h1, h2 = sp.symbols("h h1 h2", positive=True)

# %% [markdown]
# ## 2.1 Simple set with torques on sun and ring
#
# The example of the README: two torque sources, three member inertias.  Three inertias are
# tied by one kinematic constraint, so one of them (SCAP picks the carrier) ends in
# derivative causality and the model has two states.

# %%
b = Builder("planetary")
ports = b.instance(simple_planetary(h), "set")
print("ports:", ports)
b.add(Se("T_s", effort="tau_s", signals=["tau_s"]), Se("T_r", effort="tau_r", signals=["tau_r"]))
b.bond("T_s", ports["sun"])
b.bond("T_r", ports["ring"])
planetary = b.build()

causal = planetary.causality()
print(causal.describe())
assert dict(causal.storage_causality) == {"set.I_S": "integral", "set.I_R": "integral", "set.I_C": "derivative"}

# %%
model = planetary.derive()
print(model)
assert model.n_states == 2

w_s, w_r, w_c = (model.flow(f"set.I_{m}") for m in ("S", "R", "C"))
print("w_C =", sp.simplify(w_c))
# Willis (thesis): w_c = (w_s + h w_r) / (1 + h)
assert sp.simplify(w_c - (w_s + h * w_r) / (1 + h)) == 0

# %% [markdown]
# The carrier's inertia is reflected into the mass matrix (off-diagonal terms couple sun and
# ring), and the torque on the carrier inertia follows from the accelerations:

# %%
print("M =", model.mass_matrix)
I_S, I_R, I_C = sp.symbols("I_S I_R I_C")
expected_M = sp.Matrix([
    [I_S + I_C / (1 + h) ** 2, I_C * h / (1 + h) ** 2],
    [I_C * h / (1 + h) ** 2, I_R + I_C * h**2 / (1 + h) ** 2],
])
assert sp.simplify(model.mass_matrix - expected_M) == sp.zeros(2, 2)
print("torque on the carrier inertia:", sp.simplify(model.effort("set.I_C")))

# %% [markdown]
# ## 2.2 Simple set, torque relations (massless set)
#
# With massless members and a torque `tau_c` applied to the carrier, inertias `Js`, `Jr`
# hung on sun and ring take the reaction.  The effort on the bond from the set into `Js` is
# the torque the set applies to `Js`; the torque applied *to the set* at the sun is its
# negative.  Quasi-statically (accelerations zero) the derived relations are:

# %%
b = Builder("planetary-massless")
ports = b.instance(simple_planetary(h, inertias=False), "set")
b.add(Se("T_c", effort="tau_c", signals=("tau_c",)), I("Js", state="ws"), I("Jr", state="wr"))
b.bond("T_c", ports["carrier"])
b.bond(ports["sun"], "Js")
b.bond(ports["ring"], "Jr")
massless = b.build().derive()
print(massless)

static = dict.fromkeys(massless.state_derivatives, 0)
T_s = -massless.implicit_outputs[("e", massless.graph.bonds_of("Js")[0].name)].xreplace(static)
T_r = -massless.implicit_outputs[("e", massless.graph.bonds_of("Jr")[0].name)].xreplace(static)
T_c = sp.Symbol("tau_c")
print("T_s =", sp.simplify(T_s), "  T_r =", sp.simplify(T_r), "  T_c =", T_c)
assert sp.simplify(T_s - T_r / h) == 0                # thesis: T_s = T_r / h
assert sp.simplify(T_c - (-T_r * (1 / h + 1))) == 0   # thesis: T_c = -T_r (1/h + 1)
assert sp.simplify(T_s + T_r + T_c) == 0              # torque balance of a massless set

# %% [markdown]
# ## 2.3 Simple set with the sun grounded (set 3 of the gearbox)
#
# In the 7-speed gearbox the sun `S3` is held (a zero-flow source) and the ring `R3` is the
# input: the carrier turns at the fixed reduction $\omega_{C3} = h_3/(1+h_3)\,\omega_{R3}$.

# %%
b = Builder("set3")
ports = b.instance(simple_planetary(h, inertias={"R": "I_R", "C": "I_C"}), "set")
b.add(Sf("ground", flow=0), Se("T_in", effort="tau_in", signals=("tau_in",)))
b.bond(ports["sun"], "ground")
b.bond("T_in", ports["ring"])
set3 = b.build().derive()
print(set3)
assert set3.n_states == 1
w_R = set3.flow("set.I_R")
assert sp.simplify(set3.flow("set.I_C") - h / (1 + h) * w_R) == 0
assert sp.simplify(set3.mass_matrix[0, 0] - (I_R + I_C * (h / (1 + h)) ** 2)) == 0
print("w_C =", sp.simplify(set3.flow("set.I_C")), "   M =", set3.mass_matrix[0, 0])

# %% [markdown]
# ## 2.4 The Ravigneaux set
#
# Torques on the carrier and the ring, four member inertias: two kinematic constraints
# (one per sun), so two states and two inertias in derivative causality.  Which two become
# states is a choice: SCAP's storage order alone would keep the suns; `prefer_states` asks it
# to try the carrier and the ring first (as the gearbox does, to get the thesis' states).

# %%
b = Builder("ravigneaux")
ports = b.instance(ravigneaux(h1, h2), "rav")
print("ports:", ports)
for p in ("carrier", "ring"):
    b.add(Se(f"T_{p}", effort=f"tau_{p}", signals=(f"tau_{p}",)))
    b.bond(f"T_{p}", ports[p])
b.prefer_states("rav.I_C", "rav.I_R")
rav = b.build().derive()
print(rav)
assert rav.n_states == 2
assert sorted(rav.causal_graph.derivative_storage) == ["rav.I_S1", "rav.I_S2"]

w = {m: rav.flow(f"rav.I_{m}") for m in ("S1", "S2", "C", "R")}
for m, expr in w.items():
    print(f"w_{m} =", sp.simplify(expr))
assert sp.simplify(w["S2"] - ((1 + h2) * w["C"] - h2 * w["R"])) == 0             # thesis
assert sp.simplify(w["S1"] - ((1 - h2 / h1) * w["C"] + h2 / h1 * w["R"])) == 0   # thesis

# %% [markdown]
# ### Ravigneaux torque relation (massless set)
#
# Torques `tau_sun1`, `tau_sun2` applied to the suns of a massless set; carrier and ring
# inertias take the reactions.  The torque applied to the set at the ring is minus what the
# set applies to the ring inertia.

# %%
b = Builder("ravigneaux-static")
ports = b.instance(ravigneaux(h1, h2, inertias=False), "rav")
for p in ("sun1", "sun2"):
    b.add(Se(f"T_{p}", effort=f"tau_{p}", signals=(f"tau_{p}",)))
    b.bond(f"T_{p}", ports[p])
b.add(I("Jc", state="wc"), I("Jr", state="wr"))
b.bond(ports["carrier"], "Jc")
b.bond(ports["ring"], "Jr")
rav_static = b.build().derive()
assert rav_static.n_states == 2

T_s1, T_s2 = sp.symbols("tau_sun1 tau_sun2")
T_r = -rav_static.effort("Jr")
T_c = -rav_static.effort("Jc")
print("T_r =", sp.simplify(T_r), "   T_c =", sp.simplify(T_c))
assert sp.simplify(T_s2 - (T_r / h2 + T_s1 / h1)) == 0   # thesis: T_s2 = T_r/h2 + T_s1/h1
assert sp.simplify(T_s1 + T_s2 + T_r + T_c) == 0          # a massless set is in balance

# %% [markdown]
# Every relation the thesis builds its model from is reproduced by the components, so the
# gearbox of notebook 3 can be assembled from them without typing any of its matrices in.
