# The two commands of a fresh machine: `make demo` and `make test`.
# Each creates .venv when it is missing and installs hara with its pinned dependencies
# (constraints.txt); a second run installs nothing unless pyproject.toml or constraints.txt changed.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hara-installed
DEMO_DIR ?= demo_out

.PHONY: demo test lint install clean lock

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[test]'
	@touch $(STAMP)

# Simulate a default dataset, train and evaluate svm, svm_nogaze and hgb, print the results
# table and write $(DEMO_DIR)/results.json and $(DEMO_DIR)/report.md (a few minutes on 2 cores).
demo: $(STAMP)
	$(BIN)/hara demo --out $(DEMO_DIR)

# Lint and type-check, then run the suite on both cores (pytest-xdist); `-m "not slow"` skips
# the end-to-end runs of whole commands.
test: lint
	$(BIN)/python -m pytest -q -n 2 --dist loadscope

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src

# Re-resolve the pins after changing dependencies in pyproject.toml.
lock:
	rm -rf .lock-venv && $(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet -e '.[test]'
	.lock-venv/bin/python -m pip freeze --exclude-editable | grep -v '^hara' > constraints.txt
	rm -rf .lock-venv

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache .hypothesis
