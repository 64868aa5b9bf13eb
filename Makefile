# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
# Both create .venv on first use and reinstall when pyproject.toml changes.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed

.PHONY: demo test lint bench clean docs

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/bondshift demo

lint: $(STAMP)
	$(BIN)/ruff check .

test: lint
	$(BIN)/python -m pytest -q

# docs: the docs extra into .venv (docs/check_extra.py names it in one line when it is missing),
# the HTML site in docs/_build/html (warnings are errors, nitpicky), then the guides' code blocks
DOCS_STAMP = $(VENV)/.installed-docs
SPHINX     = $(BIN)/python -m sphinx -W --keep-going -n -q -d docs/_build/doctrees

$(DOCS_STAMP): pyproject.toml | $(STAMP)
	-$(BIN)/python -m pip install -q -e '.[dev,docs]' && touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	@$(BIN)/python docs/check_extra.py
	$(SPHINX) -E -b html docs docs/_build/html
	$(SPHINX) -b doctest docs docs/_build/doctest
	@echo "docs: open docs/_build/html/index.html"

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) build *.egg-info bondshift-out
