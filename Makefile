# The two commands of the README: `make demo` (the main job) and `make test`.
# Each creates its own virtual environment in .venv on first use; the demo installs only what
# the main job needs (the package and matplotlib for its plot), the tests everything.

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
DEMO_STAMP := $(VENV)/.installed-demo
TEST_STAMP := $(VENV)/.installed-test
DIALECT := autopilot/mavlink/dialect
GENERATED := $(DIALECT)/delphin.py

.PHONY: demo test lint bench install-check dialect clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# The compiled kernels are built by the install: a change to their source installs again.
KERNELS := autopilot/core/drag_aware/_kernels.c

$(DEMO_STAMP): pyproject.toml setup.py $(KERNELS) | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[plot]'
	$(BIN)/python -m autopilot.mavlink.dialect.build
	touch $(DEMO_STAMP)

$(TEST_STAMP): pyproject.toml setup.py $(KERNELS) | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,plot,bench]'
	$(BIN)/python -m autopilot.mavlink.dialect.build
	touch $(TEST_STAMP) $(DEMO_STAMP)

# The MAVLink dialect in the checkout (autopilot/mavlink/dialect/build.py), made with the venv's
# pymavlink, which the tests compare it with (the editable install's hook used its isolated
# build environment's); made again whenever one of its inputs changes.
$(GENERATED): $(DIALECT)/delphin.xml $(DIALECT)/common_extensions.xml $(DIALECT)/build.py | $(DEMO_STAMP)
	$(BIN)/python -m autopilot.mavlink.dialect.build

dialect: $(GENERATED)

# make demo DEMO_ARGS="--tuning drag_aware" flies the drag-aware MPC instead of the paper's.
DEMO_ARGS ?=

demo: $(DEMO_STAMP) $(GENERATED)
	$(BIN)/autopilot-demo $(DEMO_ARGS)

lint: $(TEST_STAMP) $(GENERATED)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports

# One worker per core; worksteal evens out the few long tests (MAVProxy, fuzz, floods).
test: lint
	$(BIN)/pytest -n auto --dist worksteal

bench: $(TEST_STAMP) $(GENERATED)
	$(BIN)/autopilot-bench

# CI: the wheel, installed into a fresh venv outside the checkout, runs from another directory.
install-check: $(TEST_STAMP) $(GENERATED)
	.ci/install-check

clean:
	rm -rf $(VENV) runs build dist $(GENERATED) $(DIALECT)/message_definitions $(DIALECT)/__pycache__
