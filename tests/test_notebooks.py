"""The notebooks (jupytext percent scripts in notebooks/) execute without error.

Each runs as a plain Python script in a fresh subprocess, with the Agg backend, in a
temporary working directory; the asserts inside the notebooks are the checks.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py"))


def test_all_five_notebooks_present():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04", "05"]


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(notebook, tmp_path):
    env = dict(os.environ)
    env["MPLBACKEND"] = "Agg"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["TMPDIR"] = str(tmp_path)  # figures the notebooks save go under tmp_path
    # compiled CasADi code: the same (git-ignored) cache the rest of the suite uses from the repo root
    env.setdefault("BONDSHIFT_CACHE", str(ROOT / ".bondshift-cache"))
    proc = subprocess.run(
        [sys.executable, str(notebook)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"{notebook.name} exited with {proc.returncode}; stderr (tail):\n{proc.stderr[-3000:]}"
