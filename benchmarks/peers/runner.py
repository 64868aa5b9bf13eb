"""Run the peer tools on the benchmark chains, one case per subprocess, with a time limit.

The peers live in their own virtual environment (default ``/tmp/bondshift-bench-peers``,
or ``$BONDSHIFT_PEERS_VENV``, or ``--peers-venv``), created on first use with the pins of
``requirements.txt`` next to this file.  It must stay separate from the project's ``.venv``:
the PyPI package ``bondgraph`` has the same import name as bondshift's core package.

Each case runs ``adapter_<tool>.py`` (see :mod:`benchmarks.peers._adapter`) with ``--limit``;
the process is killed (by its own process group id) ``GRACE`` seconds after the limit if it
has not reported by then.  Once a tool times out on a chain, its larger sizes of that chain
are skipped.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .venvs import create, install_log, installer, python_of

__all__ = ["PEERS", "PeerResult", "default_venv", "ensure_venv", "run_case", "run_peers"]

HERE = Path(__file__).resolve().parent
GRACE = 30.0
"""Seconds allowed beyond the limit for interpreter start, the tool's import and the warm-up."""


@dataclass(frozen=True)
class PeerTool:
    name: str
    dist: str
    pin: str
    adapter: str


PEERS = (
    PeerTool("bondgraph", "bondgraph", "0.2", "adapter_bondgraph.py"),
    PeerTool("BondGraphTools", "BondGraphTools", "0.4.6", "adapter_bondgraphtools.py"),
    PeerTool("pyBondGraph", "pyBondGraph", "0.4.1", "adapter_pybondgraph.py"),
)


@dataclass
class PeerResult:
    """The outcome of one case: ``status`` is ``ok``, ``wrong``, ``timeout``, ``error`` or ``skipped``."""

    tool: str
    chain: str
    n: int
    status: str
    total: float | None = None
    build: float | None = None
    causality: float | None = None
    derive: float | None = None
    detail: str = ""
    version: str = ""
    elapsed: float | None = None
    """Seconds the case ran before it finished, failed or timed out (as measured by the adapter)."""

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def default_venv() -> Path:
    return Path(os.environ.get("BONDSHIFT_PEERS_VENV", Path(tempfile.gettempdir()) / "bondshift-bench-peers"))


def _python(venv: Path) -> Path:
    return python_of(venv)


def _installed(python: Path) -> dict[str, str]:
    code = (
        "import json, importlib.metadata as m\n"
        "out = {}\n"
        f"for d in {[p.dist for p in PEERS]!r}:\n"
        "    try: out[d] = m.version(d)\n"
        "    except m.PackageNotFoundError: pass\n"
        "print(json.dumps(out))\n"
    )
    try:
        res = subprocess.run([str(python), "-c", code], capture_output=True, text=True, timeout=60, check=True)
        return json.loads(res.stdout.strip().splitlines()[-1])
    except (OSError, subprocess.SubprocessError, ValueError, IndexError):
        return {}


def ensure_venv(venv: Path, log=print) -> tuple[Path | None, dict[str, str]]:
    """Create ``venv`` with the pinned peers if needed; returns its python and the installed versions."""
    python = _python(venv)
    have = _installed(python) if python.exists() else {}
    wanted = {p.dist: p.pin for p in PEERS}
    if all(have.get(d, "").startswith(v) for d, v in wanted.items()):
        return python, have
    logfile = install_log(venv)
    log(f"installing the peer tools into {venv} (log: {logfile}) ...")
    with installer(venv) as run:
        if not create(venv, run):
            log(f"could not create the virtual environment {venv}; see {logfile}")
            return None, {}
        pip = [python, "-m", "pip", "install", "--disable-pip-version-check", "-q"]
        for tool in PEERS:
            if have.get(tool.dist, "").startswith(tool.pin):
                continue
            extra = []
            if tool.name == "pyBondGraph" and sys.version_info < (3, 13):
                extra = ["--ignore-requires-python"]  # see adapter_pybondgraph.py
            if not run(*pip, *extra, f"{tool.dist}=={tool.pin}"):
                log(f"  {tool.dist}=={tool.pin} did not install; see {logfile}")
    return python, _installed(python)


def _last_json(text: str) -> dict | None:
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except ValueError:
                return None
    return None


def _tail(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1][:160] if lines else "no output"


def run_case(python: Path, tool: PeerTool, chain: str, n: int, limit: float) -> PeerResult:
    """Run one case in a subprocess of the peers' interpreter."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    cmd = [str(python), str(HERE / tool.adapter), "--chain", chain, "--n", str(n), "--limit", str(limit)]
    with tempfile.TemporaryDirectory(prefix="bondshift-peer-") as cwd:
        proc = subprocess.Popen(
            cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
        )
        try:
            stdout, stderr = proc.communicate(timeout=limit + GRACE if limit > 0 else None)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the case's own process group, started above
            proc.communicate()
            return PeerResult(tool.name, chain, n, "timeout", detail=f"killed after {limit + GRACE:g} s")
    data = _last_json(stdout)
    if data is None:
        return PeerResult(tool.name, chain, n, "error", detail=f"exit {proc.returncode}: {_tail(stderr)}")
    times = {k: data.get(k) for k in ("total", "build", "causality", "derive")}
    common = {"version": data.get("version", ""), "elapsed": data.get("elapsed")}
    if data.get("timeout"):
        return PeerResult(tool.name, chain, n, "timeout", detail=data.get("error", ""), **common)
    if not data.get("ok"):
        return PeerResult(tool.name, chain, n, "error", detail=data.get("error", "failed"), **common)
    if data.get("wrong"):
        return PeerResult(tool.name, chain, n, "wrong", detail=data["wrong"], **common, **times)
    detail = f"{data.get('n_states', '?')} states"
    if "n_relations" in data:
        detail += f", {data['n_relations']} relations"
    return PeerResult(tool.name, chain, n, "ok", detail=detail, **common, **times)


def run_peers(python: Path, sizes, limit: float, chains=("damped", "rigid"), tools=PEERS, log=print):
    """Every (tool, chain, size) case, in that order; larger sizes are skipped after a timeout."""
    results: list[PeerResult] = []
    for tool in tools:
        for chain in chains:
            timed_out = None
            for n in sorted(sizes):
                if timed_out is not None:
                    results.append(
                        PeerResult(tool.name, chain, n, "skipped", detail=f"timed out at N={timed_out}")
                    )
                    continue
                log(f"  {tool.name:<15} {chain:<7} N={n:<5}", end="")
                r = run_case(python, tool, chain, n, limit)
                shown = r.total if r.total is not None else r.elapsed
                log(f" {r.status:<8} {'' if shown is None else f'{shown:.3f} s'}"
                    f"{'' if r.status in ('ok', 'timeout') else '  ' + r.detail[:90]}")
                if r.status == "timeout":
                    timed_out = n
                results.append(r)
    return results
