"""bondshift: the user-facing layer (command-line interface and demos) over the toolkit's packages.

The packages, in the direction of their imports:
``bondgraph`` (core) <- ``gearbox_models`` <- ``codegen`` <- ``controllers``; this package may
use all of them.
"""

__version__ = "0.1.0"
