PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

# numpy and scipy each bring an OpenBLAS thread pool; on small machines they fight
# over the cores and tiny solves slow down 100x.  Our arrays are small: one thread.
export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: demo test test-slow lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/ipp-opt mission --out out/demo --force

# The fast tier on all cores (pytest-xdist); the slow tier (soaks, many random missions)
# runs in CI after it, or by hand with make test-slow.
test: $(STAMP)
	$(BIN)/python -m pytest -n auto --dist worksteal -m "not slow" --hypothesis-profile=repeatable

test-slow: $(STAMP)
	$(BIN)/python -m pytest -n auto --dist worksteal -m slow

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
