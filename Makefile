# Two front-door commands: `make demo` (set up and run the simulated studio) and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: setup demo test test-fast bench bench-quick clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[sim,bench,test]"  # core + simulator + benchmarks + tests
	touch $(STAMP)

setup: $(STAMP)

## Set up and run the default studio in real time with the sample show (Ctrl-C ends it cleanly).
demo: $(STAMP)
	$(BIN)/studio up

## Set up and run every test (unit, integration with real Zenoh sessions, system with real processes).
## Two workers, one test file each at a time (most tests wait on real processes and sockets, not
## the CPU); beside them, in its own process, the schemathesis file (its case counts are per
## process, so it is not split over workers). Each part's output is printed when it ends.
test: $(STAMP)
	$(MAKE) --no-print-directory -j2 --output-sync=target test-files test-schemathesis

.PHONY: test-files test-schemathesis
test-files: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --ignore=tests/test_api_schemathesis.py $(PYTEST_ARGS)

test-schemathesis: $(STAMP)
	$(BIN)/python -m pytest -q tests/test_api_schemathesis.py $(PYTEST_ARGS)

## Unit and integration tiers only (no rendering-heavy or full-stack tests).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow and not integration" $(PYTEST_ARGS)

bench-quick: $(STAMP)
	for b in middleware sim tracker2d overhead; do $(BIN)/studio bench $$b --quick || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
