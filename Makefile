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

.PHONY: setup demo test paper physics params-doc bags bench constraints clean

setup: $(STAMP)

$(STAMP): requirements.txt requirements-dev.txt constraints.txt setup.py
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE
	$(BIN)/pip install --quiet --disable-pip-version-check -c constraints.txt -r requirements.txt -r requirements-dev.txt
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

# The paper's circle through the five ROS nodes (separate processes, lockstep), then the bag's evaluation.
demo: setup
	rm -rf $(OUT)/demo && mkdir -p $(OUT)/demo
	$(BIN)/wmr_bringup paper_circle --output $(OUT)/demo/paper_circle
	$(BIN)/wmr_evaluate $(OUT)/demo/paper_circle --json $(OUT)/demo/evaluation.json --figures $(OUT)/demo/figures

test: setup
	$(BIN)/python -m pytest -q

# The offline reproduction of the paper's tables and figures, as committed in docs/.
paper: setup
	mkdir -p docs/results
	$(BIN)/wmr_paper --json docs/results/paper.json --figures docs/figures > docs/results/paper.md

# The paper's experiments on the physics plant beside the kinematic one (docs/physics.md).
physics: setup
	mkdir -p docs/results
	$(BIN)/wmr_physics --figures docs/figures > docs/results/physics.md

params-doc: setup
	$(BIN)/python -m wmr_slip_control.params.doc > docs/parameters.md

# The reference recordings in bags/ (see bags/README.md).
bags: setup
	for scenario in paper_circle paper_figure8 paper_sine oil_patch oil_patch_physics; do \
	  extra="--params-file bags/record.yaml"; \
	  case $$scenario in paper_*) extra="$$extra --params-file bags/record_paper.yaml";; \
	    *_physics) extra="--params-file bags/record_physics.yaml";; esac; \
	  rm -rf bags/$$scenario && \
	  $(BIN)/wmr_bringup $$scenario --output bags/$$scenario $$extra --quiet || exit 1; \
	done
	du -sb bags

bench: setup
	$(BIN)/python benchmarks/bench_core.py
	$(BIN)/python benchmarks/bench_batch.py
	$(BIN)/python benchmarks/bench_ros.py
	$(BIN)/python benchmarks/bench_evaluate.py
	$(BIN)/python benchmarks/bench_control_rate.py
	$(BIN)/python benchmarks/bench_paths.py
	$(BIN)/python benchmarks/bench_physics.py
	$(BIN)/python benchmarks/bench_sweep.py

constraints:
	rm -rf /tmp/wmr_constraints_venv && $(PYTHON) -m venv /tmp/wmr_constraints_venv
	/tmp/wmr_constraints_venv/bin/pip install --quiet -r requirements.txt -r requirements-dev.txt
	(echo "# Every transitive pin of requirements*.txt, from 'pip freeze' of a fresh venv (Python 3.11)."; \
	 echo "# Regenerate: make constraints"; /tmp/wmr_constraints_venv/bin/pip freeze | sort) > constraints.txt

clean:
	rm -rf $(VENV) build install log $(OUT) *.egg-info
