"""codegen: derived models (:class:`bondgraph.Model`) to CasADi functions and compiled C.

May import :mod:`bondgraph`; the simulator and the controllers consume what it generates.

The layers, each usable on its own:

* :mod:`codegen.sx` – sympy -> CasADi SX (iterative, memoised; :func:`to_sx`);
* :mod:`codegen.outputs` – output specs ``"e(Cl1)"``, ``"f(Cl1)"``, ``"e[b3]"``, ...;
* :mod:`codegen.functions` – one model in one mode -> :class:`ModeFunctions`
  (``dynamics``, ``outputs``, ``jacobians``, ``state_space``) via :func:`make_functions`;
* :mod:`codegen.discretize` – zero-order-hold discretisation (:func:`zoh`);
* :mod:`codegen.compiled` – C generation, ``gcc -O2 -shared -fPIC``, on-disk cache,
  ``casadi.external`` (:func:`compile_functions`);
* :mod:`codegen.library` – :class:`ModelLibrary`, the functions of every mode on demand;
* :mod:`codegen.control_interop` – python-control ``StateSpace`` (optional extra).

Example
-------
>>> from bondgraph.library import mass_spring_damper
>>> from codegen import make_functions
>>> fns = make_functions(mass_spring_damper().derive(), ["e(d)", "f(k)"],
...                      parameters={"I_m": 1.0, "C_k": 0.5, "R_d": 0.1})
>>> float(fns.dynamics([1.0, 0.0], [2.0])[0])
1.9
"""

from .compiled import CompiledLibrary, compile_functions, default_cache_dir, find_compiler, generate_source
from .control_interop import to_statespace
from .discretize import zoh
from .errors import (
    CodegenError,
    CompilationError,
    CompilerNotFoundError,
    MissingDependencyError,
    NotLinearError,
    OutputSpecError,
    ParameterError,
    UnknownSymbolError,
    UnsupportedExpressionError,
)
from .functions import ModeFunctions, make_functions
from .library import ModelLibrary
from .outputs import bond_effort, bond_flow, effort, flow
from .sx import SUPPORTED, SXTranslator, to_sx

__all__ = [
    "SUPPORTED",
    "CodegenError",
    "CompilationError",
    "CompiledLibrary",
    "CompilerNotFoundError",
    "MissingDependencyError",
    "ModeFunctions",
    "ModelLibrary",
    "NotLinearError",
    "OutputSpecError",
    "ParameterError",
    "SXTranslator",
    "UnknownSymbolError",
    "UnsupportedExpressionError",
    "bond_effort",
    "bond_flow",
    "compile_functions",
    "default_cache_dir",
    "effort",
    "find_compiler",
    "flow",
    "generate_source",
    "make_functions",
    "to_statespace",
    "to_sx",
    "zoh",
]
