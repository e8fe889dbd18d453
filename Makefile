# Quick start: `make test` (the full suite) and `make demo` (the toy train; `make figures`: the paper's 1-D
# figures); each creates .venv when it is missing.
# Inner loop: `make test-fast` (the suite without the tests marked slow); `make lint` (ruff check, ruff format
# --check, pyright in basic mode on drake_belief/ and systems/).
# Another interpreter gets its own environment, e.g. `make test PYTHON=python3.12 VENV=.venv312`.
# The suites run in TEST_WORKERS processes (pytest-xdist; `make test TEST_WORKERS=0` runs them in this one).
PYTHON ?= python3
TEST_WORKERS ?= 2
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test test-fast demo figures lint pyright-tree bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[test]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS)

test-fast: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) -m "not slow"

# The toy train (examples/train_demo.py): pictures, replay and report per run, under demo_output/.
demo: $(STAMP)
	$(BIN)/python examples/train_demo.py --cars 1 --strategy board --out demo_output/train_board --report demo_output/train_board/report.json --html demo_output/train_board/replay.html
	$(BIN)/python examples/train_demo.py --cars 1 --strategy sweep --out demo_output/train_sweep --report demo_output/train_sweep/report.json --html demo_output/train_sweep/replay.html
	$(BIN)/python examples/train_demo.py --cars 2 --strategy auto --out demo_output/train_auto_two_cars --report demo_output/train_auto_two_cars/report.json

figures: $(STAMP)
	$(BIN)/python examples/paper_1d.py --out demo_output

lint: $(STAMP) pyright-tree
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/pyright --pythonpath $(BIN)/python

# pyright checks the package as installed: build/pyright/drake_belief mirrors drake_belief/ with systems/ as its
# systems subpackage (links, `cp -s`), rebuilt on every run so that added or moved modules are seen
# (pyproject.toml's [tool.pyright] says why).
pyright-tree:
	rm -rf build/pyright
	mkdir -p build/pyright
	cp -rs "$(CURDIR)/drake_belief" build/pyright/drake_belief
	cp -rs "$(CURDIR)/systems" build/pyright/drake_belief/systems

bench: $(STAMP)
	$(BIN)/python benchmarks/integrate_vs_octomap.py --repetitions 5
	$(BIN)/python benchmarks/scan_cost.py --runs 30
	$(BIN)/python benchmarks/cells_inside_panda.py --configurations 20
	$(BIN)/python benchmarks/fusion_query.py --runs 50
	$(BIN)/python benchmarks/planning_queries.py --repetitions 30
	$(BIN)/python benchmarks/planning_model_scale.py --repetitions 3
	$(BIN)/python benchmarks/plan_under_risk.py --pairs 20
	$(BIN)/python benchmarks/fusion_scale.py --repetitions 3
	$(BIN)/python benchmarks/mesh_links.py --repetitions 5
	$(BIN)/python benchmarks/belief_step.py --repetitions 5

clean:
	rm -rf $(VENV) demo_output .pytest_cache build
