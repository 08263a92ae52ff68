# Two commands for a fresh machine (see README.md):
#   make demo   - create .venv, install robosight alone (no extras), run `robosight demo`
#   make test   - create .venv, install robosight with its test extras, run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
CORE   := $(VENV)/.core
STAMP  := $(VENV)/.installed

.PHONY: demo test typecheck install clean

# The demo needs the core package only.
$(CORE): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e .
	touch $(CORE)

$(STAMP): pyproject.toml $(CORE)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test,eval,viewer,fast,stream,video,ros,dds]'
	# TrackEval without its declared opencv-python (see the `eval` extra in pyproject.toml).
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps 'trackeval>=1.3,<2'
	touch $(STAMP)

install: $(STAMP)

# `make demo` is asked to replace its own previous outputs; robosight itself never does so unasked.
demo: $(CORE)
	$(BIN)/robosight demo --overwrite

test: $(STAMP)
	$(BIN)/python -m ruff check src tests
	$(BIN)/python -m mypy src/robosight
	$(BIN)/python -m pytest -q

typecheck: $(STAMP)
	$(BIN)/python -m mypy src/robosight

clean:
	rm -rf $(VENV) robosight-demo .pytest_cache
