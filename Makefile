# The two commands of a fresh machine: `make demo` and `make test`.
# Each creates .venv when it is missing and installs hara with its pinned dependencies
# (constraints.txt); a second run installs nothing unless pyproject.toml or constraints.txt changed.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hara-installed
DEMO_DIR ?= demo_out

.PHONY: demo test install clean lock

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[test]'
	@touch $(STAMP)

# Until `hara demo` (recognition) is finished: simulate, summarize, compute features, draw a moment.
demo: $(STAMP)
	$(BIN)/hara simulate --minutes 6 --sessions 2 --seed 1 --out $(DEMO_DIR) --force
	$(BIN)/hara info $(DEMO_DIR)/session_000.h5
	$(BIN)/hara features $(DEMO_DIR)/session_000.h5 $(DEMO_DIR)/session_001.h5 --out $(DEMO_DIR)/features.h5 --force
	$(BIN)/hara snapshot $(DEMO_DIR)/session_000.h5 --time 60 --window 4 --out $(DEMO_DIR)/snapshot_60s.png --force

test: $(STAMP)
	$(BIN)/python -m pytest -q

# Re-resolve the pins after changing dependencies in pyproject.toml.
lock:
	rm -rf .lock-venv && $(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet -e '.[test]'
	.lock-venv/bin/python -m pip freeze --exclude-editable | grep -v '^hara' > constraints.txt
	rm -rf .lock-venv

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache .hypothesis
