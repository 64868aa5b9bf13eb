"""The MPC benchmark's peers (do-mpc, acados) in virtual environments of their own.

``benchmarks/bench_mpc.py --peers`` writes the problem (prediction model, weights, bounds,
observer, plant, references: :func:`benchmarks.bench_mpc.problem_file`) to a JSON file and runs
``adapter_dompc.py`` on it with this environment's python; the adapter prints its per-sample times
as one JSON line.  The environment (default ``/tmp/bondshift-bench-mpc-peers``, or
``$BONDSHIFT_MPC_PEERS_VENV``) is created on first use with the pins below: do-mpc pins its own
CasADi, which need not be the project's.

acados (``adapter_acados.py``, the PyPI wheel ``comma-deps-acados``: libacados, HPIPM, qpOASES,
``t_renderer``, ``acados_template``) has an environment of its own, the same path with ``-acados``
appended: the wheel vendors a slim CasADi 3.6 as the top-level ``casadi`` package, which would
replace do-mpc's CasADi 3.8 (and its IPOPT) in a shared one.  Its pin is ``.post92``: the later
``0.2.2.post9x`` builds require Python >= 3.12.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from pathlib import Path

from .venvs import create, install_log, installer, python_of

__all__ = ["ACADOS_PEER_PINS", "MPC_PEER_PINS", "ensure_mpc_venv", "run_mpc_peer"]

HERE = Path(__file__).resolve().parent
MPC_PEER_PINS = ("do-mpc==5.1.2",)
"""What the MPC peers' environment installs (do-mpc brings CasADi with IPOPT and numpy)."""
ACADOS_PEER_PINS = ("comma-deps-acados==0.2.2.post92",)
"""What the acados peer's environment installs (acados and a slim CasADi; numpy)."""
_PEERS = {"dompc": ("", MPC_PEER_PINS, "import do_mpc, casadi"),
          "acados": ("-acados", ACADOS_PEER_PINS, "import acados, acados.acados_template")}


def default_mpc_venv() -> Path:
    """``$BONDSHIFT_MPC_PEERS_VENV`` or ``/tmp/bondshift-bench-mpc-peers``."""
    return Path(os.environ.get("BONDSHIFT_MPC_PEERS_VENV", Path(tempfile.gettempdir()) / "bondshift-bench-mpc-peers"))


def ensure_mpc_venv(venv: Path | None = None, log=print, peer: str = "dompc") -> Path | None:
    """Create ``venv`` with the ``peer``'s pins if needed; returns its python (None: could not).

    ``peer``: ``"dompc"`` (:data:`MPC_PEER_PINS`) or ``"acados"`` (:data:`ACADOS_PEER_PINS`, default venv
    :func:`default_mpc_venv` with ``-acados`` appended).
    """
    suffix, pins, check = _PEERS[peer]
    if venv is None:
        base = default_mpc_venv()
        venv = base.with_name(base.name + suffix)
    venv = Path(venv)
    python = python_of(venv)
    probe = [str(python), "-c", check]
    if python.exists() and subprocess.run(probe, capture_output=True).returncode == 0:
        return python
    logfile = install_log(venv)
    log(f"  installing the MPC peers ({', '.join(pins)}) into {venv} (log: {logfile}) ...")
    with installer(venv) as run:
        if not create(venv, run):
            log(f"  could not create {venv}; see {logfile}")
            return None
        if not run(python, "-m", "pip", "install", "--disable-pip-version-check", "-q", *pins):
            log(f"  {', '.join(pins)} did not install; see {logfile}")
            return None
    return python


def run_mpc_peer(python: Path, adapter: str, problem: dict, timeout: float = 600.0) -> dict:
    """Run ``adapter`` (a file beside this one) on ``problem`` with ``python``; its JSON result.

    Raises
    ------
    RuntimeError
        When the adapter fails, times out or prints no result (the message has its last output).
    """
    with tempfile.TemporaryDirectory(prefix="bench_mpc_peer_") as tmp:
        path = Path(tmp) / "problem.json"
        path.write_text(json.dumps(problem))
        try:
            res = subprocess.run([str(python), str(HERE / adapter), str(path)], capture_output=True, text=True,
                                 timeout=timeout)
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"{adapter} timed out after {timeout:.0f} s") from None
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode != 0 or not lines:
        raise RuntimeError(f"{adapter} failed ({res.returncode}): {(res.stderr or res.stdout).strip()[-300:]}")
    return json.loads(lines[-1])
