PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

# numpy and scipy each bring an OpenBLAS thread pool; on small machines they fight
# over the cores and tiny solves slow down 100x.  Our arrays are small: one thread.
export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: demo test test-slow explore lint bench figures clean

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
	$(BIN)/python -m pytest -n auto --dist worksteal -m slow --hypothesis-profile=repeatable

# The slow tier with fresh random examples each run: a bug hunt, not a gate (a failure
# prints the hypothesis seed that reproduces it).
explore: $(STAMP)
	$(BIN)/python -m pytest -n auto --dist worksteal -m slow

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(BIN)/python $$f || exit 1; done

# Every docs figure the code draws in minutes (about 6 on 2 cores), each with its printed
# numbers beside it (docs/figures/*.json, checked by tests/test_docs_figures.py); not run
# in CI.  The study figures (docs/figures/study100/ but fig1) come from the sweeps of
# docs/reproduction.md and docs/planning.md.
figures: $(STAMP)
	$(BIN)/python examples/sensor_figure.py --docs
	$(BIN)/python examples/trajectory_figure.py --docs
	$(BIN)/python examples/fig1_paths.py --docs
	$(BIN)/python examples/polygon_field.py --docs
	$(BIN)/python examples/lattice_fill_figure.py --docs
	$(BIN)/python examples/compare_formulations.py --docs --out out/compare

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
