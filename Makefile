# wmr_slip_control: `make demo` runs the main job, `make test` the tests; both set up the venv first.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out

# DDS stays on the loopback interface; tests and tools also choose their own domain ids.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup demo test paper bench constraints clean

setup: $(STAMP)

$(STAMP): requirements.txt requirements-dev.txt constraints.txt setup.py
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE
	$(BIN)/pip install --quiet --disable-pip-version-check -c constraints.txt -r requirements.txt -r requirements-dev.txt
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: setup
	$(BIN)/wmr_paper --json $(OUT)/paper.json --figures $(OUT)/figures

test: setup
	$(BIN)/python -m pytest -q

paper: setup
	$(BIN)/wmr_paper --json docs/results/paper.json --figures docs/figures | tee docs/results/paper.md

bench: setup
	$(BIN)/python benchmarks/bench_core.py

constraints:
	rm -rf /tmp/wmr_constraints_venv && $(PYTHON) -m venv /tmp/wmr_constraints_venv
	/tmp/wmr_constraints_venv/bin/pip install --quiet -r requirements.txt -r requirements-dev.txt
	(echo "# Every transitive pin of requirements*.txt, from 'pip freeze' of a fresh venv (Python 3.11)."; \
	 echo "# Regenerate: make constraints"; /tmp/wmr_constraints_venv/bin/pip freeze | sort) > constraints.txt

clean:
	rm -rf $(VENV) build install log $(OUT) *.egg-info
