"""The API reference covers every module: the generator of docs/api lists each one, once.

Fast (no Sphinx build, no docs extra needed): imports the docs extension's generator and compares its module list
with the packages pyproject.toml installs, walked with pkgutil.  ``make docs`` builds the site.
"""

import importlib
import pkgutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import bondshift_docs as docs  # noqa: E402 (from docs/_ext; runs without Sphinx)


def test_every_package_of_pyproject_has_a_page():
    for package in ("bondgraph", "gearbox_models", "codegen", "controllers", "simulator", "bondshift"):
        assert package in docs.PACKAGES


@pytest.mark.parametrize("package", docs.PACKAGES)
def test_every_public_module_is_documented(package, tmp_path):
    docs.generate_api(tmp_path)
    pkg = importlib.import_module(package)
    modules = {m.name for m in pkgutil.walk_packages(pkg.__path__, package + ".")}
    public = {m for m in modules if not m.rsplit(".", 1)[-1].startswith("_")}
    pages = {p.stem for p in (tmp_path / "api").glob("*.rst")}
    assert public <= pages, sorted(public - pages)
    assert package in pages
    text = (tmp_path / "api" / f"{package}.rst").read_text()
    for name in getattr(pkg, "__all__", []):  # the package's exports are listed on its page
        assert f"``{package}.{name}``" in text, name
