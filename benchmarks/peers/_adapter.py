"""Shared harness of the peer adapter scripts (runs inside the peers' virtual environment).

Each adapter script defines, for one peer tool, how to build the two benchmark chains and
how to assign causality and derive equations, then calls :func:`main`.  One invocation
measures one case and prints one JSON line on stdout::

    python adapter_X.py --chain damped|rigid --n N [--limit SECONDS] [--warmup N]

The chains are those of :func:`bondgraph.library.damped_chain` and
:func:`bondgraph.library.rigid_chain` of bondshift:

* damped: an effort source on the first of ``n`` 1-junctions, each with an inertia; every
  neighbour pair of 1-junctions is joined through a 0-junction carrying a damper (R).
* rigid: the same ``n`` inertias, each neighbour pair joined by a transformer instead.

Only the tool's own work is timed (build, causality, derivation); importing the tool is
not.  ``--limit`` arms ``SIGALRM`` once the tool is imported, so a case that exceeds it
reports ``timeout`` (the runner also kills the process a little later as a safeguard).
A small warm-up case (``--warmup``, default 2 inertias) runs first, as bondshift's own
benchmark also warms up, so that first-call costs of sympy are not charged to one size.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass


class CaseTimeoutError(Exception):
    """The case ran past ``--limit``."""


@dataclass
class Peer:
    """How one peer tool builds, assigns causality and derives.

    ``build_damped(n)`` and ``build_rigid(n)`` return the tool's model; ``causality(model)``
    assigns causality (``None`` when the tool has no separate step); ``derive(model)``
    derives the equations and returns a short summary dict (e.g. the number of states).
    """

    name: str
    version: Callable[[], str]
    build_damped: Callable[[int], object]
    build_rigid: Callable[[int], object]
    causality: Callable[[object], None] | None
    derive: Callable[[object], dict]


def _alarm(signum, frame):
    raise CaseTimeoutError()


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    text = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def run_case(peer: Peer, chain: str, n: int) -> dict:
    """Build, assign causality and derive one chain; times in seconds."""
    build = peer.build_damped if chain == "damped" else peer.build_rigid
    out: dict = {}
    t0 = time.perf_counter()
    model = build(n)
    t1 = time.perf_counter()
    out["build"] = t1 - t0
    if peer.causality is not None:
        peer.causality(model)
    t2 = time.perf_counter()
    out["causality"] = t2 - t1 if peer.causality is not None else None
    summary = peer.derive(model)
    t3 = time.perf_counter()
    out["derive"] = t3 - t2
    out["total"] = t3 - t0
    out.update(summary)
    return out


def main(peer: Peer, argv: list[str] | None = None) -> None:
    """Parse the command line, run one case and print its JSON result."""
    ap = argparse.ArgumentParser(description=f"benchmark case for {peer.name}")
    ap.add_argument("--chain", choices=("damped", "rigid"), required=True)
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--limit", type=float, default=60.0, help="seconds allowed for the case (0: none)")
    ap.add_argument("--warmup", type=int, default=2, help="inertias of the warm-up case (0: none)")
    args = ap.parse_args(argv)
    result: dict = {"tool": peer.name, "chain": args.chain, "n": args.n}
    try:
        result["version"] = peer.version()
    except Exception as exc:  # the tool could not even be imported
        result.update(ok=False, timeout=False, error=_short(exc))
        print(json.dumps(result))
        return
    if args.warmup:
        try:
            run_case(peer, args.chain, args.warmup)
        except Exception:  # the real case reports the error
            pass
    signal.signal(signal.SIGALRM, _alarm)
    if args.limit > 0:
        signal.setitimer(signal.ITIMER_REAL, args.limit)
    t0 = time.perf_counter()
    try:
        result.update(run_case(peer, args.chain, args.n))
        result.update(ok=True, timeout=False)
    except CaseTimeoutError:
        result.update(ok=False, timeout=True, error=f"timeout after {args.limit:g} s")
    except Exception as exc:
        result.update(ok=False, timeout=False, error=_short(exc))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    result["elapsed"] = time.perf_counter() - t0
    print(json.dumps(result))
    sys.stdout.flush()
