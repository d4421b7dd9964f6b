# prps: the two commands a new user needs are `make run` and `make test` (both install first).
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
export PYTHONHASHSEED = 0

.PHONY: install run generate check-generated test test-fast lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,plot,bench,dask]"
	touch $(STAMP)

install: $(STAMP)

## the main job: simulate the end-to-end case, write its results and figures to out/end_to_end/
run: $(STAMP)
	$(VENV)/bin/prps run end_to_end --plot

## regenerate src/prps_generated/ from codegen/ (deterministic)
generate: $(STAMP)
	$(PY) -m codegen

## fail if the committed kernels differ from a fresh generation
check-generated: $(STAMP)
	@tmp=$$(mktemp -d) && $(PY) -m codegen $$tmp >/dev/null && \
	  diff -r -x __pycache__ src/prps_generated $$tmp && echo "generated kernels are fresh"; \
	  status=$$?; rm -rf $$tmp; exit $$status

## install, check the kernels are fresh, run every test
test: check-generated
	$(PY) -m pytest -q

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

lint: $(STAMP)
	$(PY) -m pip install --quiet ruff
	$(VENV)/bin/ruff check src codegen tests

## the benchmarks (about 10 minutes); OpenBLAS threads would compete with prps's own
bench: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m benchmarks

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
