# The two commands of the README: `make demo` (the main job) and `make test`.
# Each creates its own virtual environment in .venv on first use and installs into it exactly the
# locked, hash-checked set of requirements/ (demo.txt: the package and matplotlib for its plot;
# test.txt: everything the tests, lint and benchmarks use), then the package itself without
# touching that set. `make lock` re-resolves the lock after a change to pyproject.toml;
# `make lock-upgrade` moves every pin to the newest release on purpose (then run `make test`).

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
DEMO_STAMP := $(VENV)/.installed-demo
TEST_STAMP := $(VENV)/.installed-test
DIALECT := autopilot/mavlink/dialect
GENERATED := $(DIALECT)/delphin.py
LOCKS := requirements
DEMO_LOCK := $(LOCKS)/demo.txt
TEST_LOCK := $(LOCKS)/test.txt

.PHONY: demo test lint bench install-check dialect clean lock lock-upgrade

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# The compiled kernels are built by the install where a C compiler is found (setup.py): a change
# to their source installs again. Without one the package runs them in Python.
KERNELS := autopilot/core/control/drag_aware/_kernels.c
# The locked set first (every file checked against its hash; --no-deps: nothing but the lock),
# then the package on that set's setuptools (--no-build-isolation: no unpinned build tools).
# setuptools boxes a note into every editable install (folders named like the package may shadow
# it: not so here, where the checkout is the package); the filter keeps it out of the output.
LOCKED = @echo "installing the locked set $(1) (hash-checked)" && \
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --require-hashes --no-deps -r $(1) && \
	PYTHONWARNINGS="ignore:Editable installation" $(BIN)/python -m pip install --quiet \
		--disable-pip-version-check --no-deps --no-build-isolation -e . && \
	$(BIN)/python -m pip check --disable-pip-version-check

$(DEMO_STAMP): pyproject.toml setup.py $(KERNELS) $(DEMO_LOCK) | $(BIN)/python
	$(call LOCKED,$(DEMO_LOCK))
	$(BIN)/python -m autopilot.mavlink.dialect.build
	touch $(DEMO_STAMP)

$(TEST_STAMP): pyproject.toml setup.py $(KERNELS) $(TEST_LOCK) | $(BIN)/python
	$(call LOCKED,$(TEST_LOCK))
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
	$(BIN)/autopilot-bench --markdown docs/benchmarks.md

# CI: the wheel, installed into a fresh venv outside the checkout, runs from another directory.
install-check: $(TEST_STAMP) $(GENERATED)
	.ci/install-check

clean:
	rm -rf $(VENV) $(VENV)-lock runs build dist $(GENERATED) $(DIALECT)/message_definitions $(DIALECT)/__pycache__

# The lock: resolved by pip-tools (itself locked, in a venv of its own) for this Python, with the
# hash of every file a release offers, so the same lock installs on x86_64 and aarch64. `lock`
# keeps every pin that still satisfies pyproject.toml; `lock-upgrade` takes the newest of each.
LOCK_VENV := $(VENV)-lock
PIP_COMPILE = $(LOCK_VENV)/bin/pip-compile --quiet --generate-hashes --allow-unsafe \
	--no-emit-index-url --no-emit-find-links --strip-extras $(1)

$(LOCK_VENV)/bin/pip-compile: $(LOCKS)/lock-tools.txt
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet --require-hashes --no-deps -r $(LOCKS)/lock-tools.txt

lock: $(LOCK_VENV)/bin/pip-compile
	$(call PIP_COMPILE,) --extra test --extra plot --extra bench --extra campaign \
		-o $(TEST_LOCK) pyproject.toml $(LOCKS)/tools.in
	$(call PIP_COMPILE,) --extra plot -o $(DEMO_LOCK) pyproject.toml $(LOCKS)/tools.in $(LOCKS)/demo.in

lock-upgrade: $(LOCK_VENV)/bin/pip-compile
	$(call PIP_COMPILE,--upgrade) --extra test --extra plot --extra bench --extra campaign \
		-o $(TEST_LOCK) pyproject.toml $(LOCKS)/tools.in
	$(call PIP_COMPILE,--upgrade) --extra plot -o $(DEMO_LOCK) pyproject.toml $(LOCKS)/tools.in $(LOCKS)/demo.in
