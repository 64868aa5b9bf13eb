"""Derived models on disk: the CasADi functions of a bond graph in one mode, kept between processes.

Deriving a mode of the powertrain symbolically (causality, local equations, the implicit state
equations) takes about a second; the result, once translated by :func:`codegen.make_functions`,
is a handful of CasADi SX functions.  :func:`cached_mode_functions` stores those functions in the
per-user cache folder (``<codegen.compiled.cache_root()>/models``, beside the compiled libraries)
so a later process loads them in milliseconds instead of deriving again.

Key
    SHA-256 of a canonical text of the bond graph (every element with its fields, sympy values by
    :func:`sympy.srepr`, the bonds, ports and preferred states), the mode, the derivation options,
    the output specs, the parameter values and the input order, plus the *code version*: the
    installed bondshift version, the CasADi and sympy versions and a hash of the source of every
    module of :mod:`bondgraph` and :mod:`codegen` (the code that derives and translates).  Any edit
    of that code, or of the model, gives a new key; old entries are simply no longer read.

Entry
    One text file ``<key>.json``: a first line ``bondshift-derived-model 1 <size> <sha256>`` and a
    JSON body (names, parameter values, and each function as CasADi's own text serialisation,
    :meth:`casadi.Function.serialize`; no pickle).  It is written to a temporary file in the same
    folder and renamed into place, so a reader sees either no entry or a complete one.  On read,
    the body's size and SHA-256 must match the first line and every function must deserialise to
    an ``SXFunction`` with the recorded inputs and outputs; otherwise the entry is rebuilt (a
    warning on the logger ``codegen.model_cache`` says why), never half-used.

Trust model
    Deserialising a CasADi function is parsing a program: an entry planted by someone else could
    make the process compute something else (or, through a crafted stream, worse).  The cache is
    therefore read only from a folder that the current user owns and that neither the group nor
    others may write (checked on POSIX for the cache folder and its ``models`` folder); otherwise
    the cache is not used (derivation as without a cache, one warning).  That is the same trust
    the compile cache next to it needs, whose shared libraries are loaded as code.  The checksum
    protects against truncation and corruption, not against an attacker with write access.

``BONDSHIFT_MODEL_CACHE=0`` turns the cache off (every mode is derived), e.g. to time the
derivation.

Derived values
    :func:`load_values` and :func:`store_values` keep plain JSON values (numbers, strings,
    lists, string-keyed maps) derived from some content the same way, in
    ``<codegen.compiled.cache_root()>/values``: the key is the SHA-256 of a kind, the content's
    canonical text (as above) and the code version, extended by the source of the modules the
    caller names; the entry has the same checked first line (format ``bondshift-derived-values``)
    and records its kind and key, written atomically, read only from a trusted folder, rebuilt
    when it does not verify.  Nothing in such an entry is code; it is still read only where the
    user alone can write, since a planted value would change results.  E.g. the numbers of a
    gear (its ratio, static torques and reflected inertia), which take a symbolic derivation and
    simplification per gear (:mod:`bondshift.mode_store`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import stat
import weakref
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import casadi as ca

from .compiled import cache_root
from .files import write_bytes_atomic

if TYPE_CHECKING:
    from bondgraph import BondGraph

    from .functions import ModeFunctions

__all__ = [
    "MODEL_CACHE_ENV",
    "cached_mode_functions",
    "code_version",
    "graph_fingerprint",
    "load_values",
    "model_cache_dir",
    "store_values",
    "values_cache_dir",
]

MODEL_CACHE_ENV = "BONDSHIFT_MODEL_CACHE"
"""Environment variable: ``0`` (or ``off``, ``no``, ``false``) turns the derived-model cache off."""

_FORMAT = "bondshift-derived-model"
_VERSION = 1
_ROLES = ("dynamics", "outputs", "jacobians", "state_space")
_log = logging.getLogger(__name__)
_warned: set[str] = set()
_fingerprints: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Graph -> its fingerprint (a graph is immutable; the plant asks once per mode)."""


def model_cache_dir() -> Path:
    """The folder of derived-model entries: ``<codegen.compiled.cache_root()>/models``."""
    return cache_root() / "models"


def _enabled() -> bool:
    return os.environ.get(MODEL_CACHE_ENV, "1").strip().lower() not in ("0", "off", "no", "false")


def _warn_once(message: str) -> None:
    if message not in _warned:
        _warned.add(message)
        _log.warning(message)


@lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of the code a cached model depends on (bondshift, CasADi, sympy versions; bondgraph, codegen source)."""
    import sympy

    from bondgraph import __file__ as bondgraph_init

    try:
        from importlib.metadata import version

        package = version("bondshift")
    except Exception:  # not installed (a source checkout on sys.path): the source hash still keys
        package = "unknown"
    h = hashlib.sha256(f"{package}\0{ca.__version__}\0{sympy.__version__}\0{_VERSION}".encode())
    for folder in (Path(bondgraph_init).parent, Path(__file__).parent):
        for path in sorted(folder.glob("*.py")):
            h.update(f"\0{folder.name}/{path.name}\0".encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _canonical(value: Any) -> Any:
    """A JSON-able, order-stable form of a graph's contents (sympy by srepr, floats exactly)."""
    import sympy as sp

    if isinstance(value, sp.Basic):
        return ["sympy", sp.srepr(value)]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = [(f.name, _canonical(getattr(value, f.name))) for f in dataclasses.fields(value) if f.init]
        return [type(value).__module__ + "." + type(value).__qualname__, fields]
    if isinstance(value, Mapping):
        return ["map", [[_canonical(k), _canonical(v)] for k, v in value.items()]]
    if isinstance(value, (list, tuple)):
        return ["seq", [_canonical(v) for v in value]]
    if isinstance(value, (frozenset, set)):
        return ["set", sorted(json.dumps(_canonical(v), sort_keys=True) for v in value)]
    if isinstance(value, float):
        return ["float", value.hex()]
    if value is None or isinstance(value, (bool, int, str)):
        return value
    raise TypeError(f"no canonical form for {type(value).__name__}")


def graph_fingerprint(graph: BondGraph) -> str:
    """SHA-256 of the graph's content: elements with all their fields, bonds, ports, preferred states.

    Raises
    ------
    TypeError
        For an element field that has no canonical form (such a graph is not cached).
    """
    known = _fingerprints.get(graph)
    if known is not None:
        return known
    content = [graph.name, _canonical(dict(graph.elements)), _canonical(graph.bonds), _canonical(dict(graph.ports)),
               list(graph.preferred_states)]
    digest = hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    _fingerprints[graph] = digest
    return digest


def _key(graph: BondGraph, mode: Mapping[str, str] | None, simplify: bool | None, outputs: Mapping[str, Any],
         parameters: Mapping[str, float], inputs: Sequence[str] | None, jacobians: bool) -> str | None:
    try:
        content = {
            "graph": graph_fingerprint(graph),
            "mode": sorted((mode or {}).items()),
            "simplify": simplify,
            "outputs": _canonical(dict(outputs)),
            "parameters": _canonical(dict(sorted(parameters.items()))),
            "inputs": None if inputs is None else list(inputs),
            "jacobians": jacobians,
            "code": code_version(),
        }
    except TypeError as exc:  # e.g. a callable output spec: derive without the cache
        _log.debug("derived-model cache not used: %s", exc)
        return None
    return hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _trusted(folder: Path) -> bool:
    """Whether ``folder`` (and the cache root above it) is the user's own and writable by nobody else."""
    if os.name != "posix":
        return True
    for path in (folder.parent, folder):
        try:
            st = path.stat()
        except FileNotFoundError:
            continue
        if st.st_uid != os.getuid() or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            _warn_once(f"derived-model cache not used: {path} is not owned by you or is writable by others "
                       f"(mode {stat.filemode(st.st_mode)}); set {'BONDSHIFT_CACHE_DIR'} to a folder of your own")
            return False
    return True


def cached_mode_functions(
    graph: BondGraph,
    mode: Mapping[str, str] | None = None,
    outputs: Mapping[str, Any] | Sequence[Any] | None = None,
    parameters: Mapping[Any, float] | None = None,
    *,
    inputs: Sequence[Any] | None = None,
    jacobians: bool = True,
    simplify: bool | None = False,
    cache_dir: str | os.PathLike | None = None,
) -> ModeFunctions:
    """``make_functions(graph.derive(mode, simplify=simplify), outputs, parameters, ...)``, from disk when cached.

    Parameters
    ----------
    graph, mode, simplify
        The bond graph, the mode to derive (``None``: its default) and
        :meth:`bondgraph.BondGraph.derive`'s ``simplify``.
    outputs, parameters, inputs, jacobians
        As for :func:`codegen.make_functions` (callable output specs are derived every time: they
        have no content to key on).
    cache_dir
        The entries' folder (default :func:`model_cache_dir`).

    Returns
    -------
    codegen.ModeFunctions
        The same functions as without the cache (SX functions, not compiled).
    """
    from .functions import check_parameter_values, make_functions
    from .outputs import normalize_outputs

    def build() -> ModeFunctions:
        model = graph.derive(mode, simplify=simplify)
        return make_functions(model, outputs, parameters, inputs=inputs, jacobians=jacobians)

    if not _enabled():
        return build()
    specs = normalize_outputs(outputs)
    values = check_parameter_values(parameters)
    names = None if inputs is None else [getattr(s, "name", s) for s in inputs]
    key = _key(graph, mode, simplify, specs or {"<states>": None}, values, names, jacobians)
    folder = Path(cache_dir) if cache_dir is not None else model_cache_dir()
    if key is None or not _trusted(folder):
        return build()
    path = folder / f"{key[:40]}.json"
    if path.exists():
        fns, problem = _read(path)
        if fns is not None:
            return fns
        _log.warning("derived-model cache: %s %s; rebuilding it", path, problem)
    fns = build()
    try:
        _write(path, fns)
    except OSError as exc:  # a read-only or full disk: the run goes on without the entry
        _warn_once(f"derived-model cache: could not write {path} ({exc})")
    return fns


def _body(fns: ModeFunctions) -> dict[str, Any]:
    functions = {}
    for role in _ROLES:
        f = getattr(fns, role)
        if f is not None:
            functions[role] = {"text": f.serialize(), "inputs": f.name_in(), "outputs": f.name_out()}
    return {
        "format": _FORMAT,
        "name": fns.name,
        "mode": [list(p) for p in fns.mode],
        "state_names": list(fns.state_names),
        "input_names": list(fns.input_names),
        "output_names": list(fns.output_names),
        "parameter_names": list(fns.parameter_names),
        "state_elements": list(fns.state_elements),
        "parameter_values": {k: float(v) for k, v in fns.parameter_values.items()},
        "is_linear": bool(fns.is_linear),
        "functions": functions,
    }


def _write(path: Path, fns: ModeFunctions) -> None:
    if fns.compiled:
        raise ValueError("only SX functions are cached")
    body = json.dumps(_body(fns), separators=(",", ":")).encode()
    head = f"{_FORMAT} {_VERSION} {len(body)} {hashlib.sha256(body).hexdigest()}\n".encode()
    write_bytes_atomic(path, head + body, mode=0o600, folder_mode=0o700)


def _read(path: Path) -> tuple[ModeFunctions | None, str]:
    """The entry's functions, or None and why it is not usable."""
    from .functions import ModeFunctions

    try:
        data = path.read_bytes()
    except OSError as exc:
        return None, f"is unreadable ({type(exc).__name__})"
    head, sep, body = data.partition(b"\n")
    parts = head.decode("ascii", "replace").split()
    if not sep or len(parts) != 4 or parts[0] != _FORMAT or parts[1] != str(_VERSION):
        return None, "has no valid first line"
    if not parts[2].isdigit() or int(parts[2]) != len(body):
        return None, f"is truncated or extended ({len(body)} bytes, {parts[2]} when written)"
    if hashlib.sha256(body).hexdigest() != parts[3]:
        return None, "does not match the checksum recorded when it was written"
    try:
        doc = json.loads(body)
        functions = {}
        for role, entry in doc["functions"].items():
            if role not in _ROLES:
                return None, f"names an unknown function role {role!r}"
            f = ca.Function.deserialize(entry["text"])
            if f.class_name() != "SXFunction" or f.name_in() != entry["inputs"] or f.name_out() != entry["outputs"]:
                return None, f"holds a {role} function that is not the SX function recorded"
            functions[role] = f
        fns = ModeFunctions(
            name=doc["name"],
            mode=tuple(tuple(p) for p in doc["mode"]),
            state_names=tuple(doc["state_names"]),
            input_names=tuple(doc["input_names"]),
            output_names=tuple(doc["output_names"]),
            parameter_names=tuple(doc["parameter_names"]),
            state_elements=tuple(doc["state_elements"]),
            parameter_values=MappingProxyType({k: float(v) for k, v in doc["parameter_values"].items()}),
            dynamics=functions["dynamics"],
            outputs=functions["outputs"],
            jacobians=functions.get("jacobians"),
            state_space=functions.get("state_space"),
            is_linear=bool(doc["is_linear"]),
        )
    except (ValueError, KeyError, TypeError, RuntimeError) as exc:
        return None, f"does not parse ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})"
    return fns, ""


# ---------------------------------------------------------------------------------------------
# derived values: plain JSON keyed the same way
# ---------------------------------------------------------------------------------------------

_VALUES_FORMAT = "bondshift-derived-values"


def values_cache_dir() -> Path:
    """The folder of derived-value entries: ``<codegen.compiled.cache_root()>/values``."""
    return cache_root() / "values"


@lru_cache(maxsize=16)
def _sources_version(sources: tuple[str, ...]) -> str:
    """:func:`code_version` extended by the source of ``sources`` (``.py`` files, or every ``.py`` of a folder)."""
    h = hashlib.sha256(code_version().encode())
    for source in sources:
        path = Path(source)
        for file in sorted(path.glob("*.py")) if path.is_dir() else [path]:
            h.update(f"\0{file.parent.name}/{file.name}\0".encode())
            h.update(file.read_bytes())
    return h.hexdigest()


def _values_key(kind: str, content: Any, sources: Sequence[str | os.PathLike]) -> str | None:
    try:
        text = json.dumps({"kind": kind, "content": _canonical(content),
                           "code": _sources_version(tuple(str(s) for s in sources))},
                          sort_keys=True, separators=(",", ":"))
    except TypeError as exc:
        _log.debug("derived-value cache not used: %s", exc)
        return None
    return hashlib.sha256(text.encode()).hexdigest()


def _values_path(kind: str, content: Any, sources: Sequence[str | os.PathLike],
                 cache_dir: str | os.PathLike | None) -> tuple[Path, str] | None:
    """The entry's path and key, or None where the cache is off, the content has no key or the folder is not trusted."""
    if not _enabled():
        return None
    key = _values_key(kind, content, sources)
    folder = Path(cache_dir) if cache_dir is not None else values_cache_dir()
    if key is None or not _trusted(folder):
        return None
    return folder / f"{key[:40]}.json", key


def load_values(kind: str, content: Any, *, sources: Sequence[str | os.PathLike] = (),
                cache_dir: str | os.PathLike | None = None) -> Any:
    """The value stored for ``kind`` and ``content`` by :func:`store_values`, or ``None`` (none, or not usable).

    Parameters
    ----------
    kind : str
        What the value is (part of the key and recorded in the entry).
    content : object
        What the value is derived from (dataclasses, mappings, sequences, numbers, strings, sympy
        objects: the canonical form of :func:`graph_fingerprint`).
    sources : sequence of path-like
        Modules (``.py`` files or folders of them) whose source the value depends on, beyond
        :func:`code_version`'s.
    cache_dir : path-like, optional
        The entries' folder (default :func:`values_cache_dir`).

    Returns
    -------
    object or None
        The JSON value as stored (tuples come back as lists).
    """
    located = _values_path(kind, content, sources, cache_dir)
    if located is None or not located[0].exists():
        return None
    path, key = located
    try:
        data = path.read_bytes()
    except OSError as exc:
        _log.warning("derived-value cache: %s is unreadable (%s); rebuilding it", path, type(exc).__name__)
        return None
    head, sep, body = data.partition(b"\n")
    parts = head.decode("ascii", "replace").split()
    problem = ""
    if not sep or len(parts) != 4 or parts[0] != _VALUES_FORMAT or parts[1] != str(_VERSION):
        problem = "has no valid first line"
    elif not parts[2].isdigit() or int(parts[2]) != len(body):
        problem = f"is truncated or extended ({len(body)} bytes, {parts[2]} when written)"
    elif hashlib.sha256(body).hexdigest() != parts[3]:
        problem = "does not match the checksum recorded when it was written"
    else:
        try:
            doc = json.loads(body)
            if doc.get("kind") != kind or doc.get("key") != key or "value" not in doc:
                problem = "records another kind or key"
            else:
                return doc["value"]
        except (ValueError, AttributeError) as exc:
            problem = f"does not parse ({type(exc).__name__})"
    _log.warning("derived-value cache: %s %s; rebuilding it", path, problem)
    return None


def store_values(kind: str, content: Any, value: Any, *, sources: Sequence[str | os.PathLike] = (),
                 cache_dir: str | os.PathLike | None = None) -> None:
    """Store ``value`` (JSON: numbers, strings, lists, string-keyed maps) for :func:`load_values`.

    Parameters are :func:`load_values`'s, and the value.  Nothing is stored where the cache is
    off or not trusted; a folder that cannot be written is one warning, never an error.

    Raises
    ------
    TypeError
        For a value that is not JSON.
    """
    located = _values_path(kind, content, sources, cache_dir)
    if located is None:
        return
    path, key = located
    body = json.dumps({"format": _VALUES_FORMAT, "kind": kind, "key": key, "value": value},
                      separators=(",", ":"), allow_nan=False).encode()
    head = f"{_VALUES_FORMAT} {_VERSION} {len(body)} {hashlib.sha256(body).hexdigest()}\n".encode()
    try:
        write_bytes_atomic(path, head + body, mode=0o600, folder_mode=0o700)
    except OSError as exc:
        _warn_once(f"derived-value cache: could not write {path} ({exc})")
