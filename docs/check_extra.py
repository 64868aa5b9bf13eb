"""``make docs`` guard: exit 1 with one line naming the extra when Sphinx or MyST is missing."""

import importlib.util
import sys

MISSING = [m for m in ("sphinx", "myst_parser", "furo") if importlib.util.find_spec(m) is None]
if MISSING:
    print(
        f"error: the docs need the 'docs' extra ({', '.join(MISSING)} not installed): "
        "pip install -e '.[docs]' (make docs installs it into .venv)",
        file=sys.stderr,
    )
    sys.exit(1)
