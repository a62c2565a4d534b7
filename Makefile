PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install test lint bench figures clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: install
	$(BIN)/python -m pytest

lint: install
	$(BIN)/ruff check dough_cli tests scripts

bench: install
	$(BIN)/python scripts/bench_roll.py
	$(BIN)/python scripts/bench_plan.py

# Every table and figure of the paper, from nothing: the generated data and results are removed and
# made again (collect, train, calibrate, every experiment, REPORT.md). EXECUTOR=serial JOBS=1 runs
# everything in one process at a time, to compare.
# The steps below `figures` form a graph, run JOBS at a time: while dough A's experiment runs, dough C
# is trained and the stiffnesses palpated. Each experiment spreads its trials over the cores itself;
# the palpations share data/calibration/stiffness.json, so they run one after another.
EXECUTOR ?= process
JOBS ?= 2
DOUGH := $(BIN)/dough
FIGURE_STEPS := fig-collect-A fig-collect-C fig-train-A fig-train-C fig-force fig-palpate \
	fig2 fig3a fig3b fig4 fig-report
.PHONY: $(FIGURE_STEPS)

figures: install
	rm -rf data/sim data/models data/calibration results
	$(MAKE) --no-print-directory -j$(JOBS) --output-sync=line fig-report

fig-collect-A:
	$(DOUGH) collect --dough A --session A-paper
fig-collect-C:
	$(DOUGH) collect --dough C --session C-paper
fig-train-A: fig-collect-A
	$(DOUGH) train --dough A
fig-train-C: fig-collect-C
	$(DOUGH) train --dough C
fig-force:
	$(DOUGH) calibrate-stiffness --force-model
fig-palpate: fig-force
	for d in C W2 B W4 A; do $(DOUGH) calibrate-stiffness --dough $$d || exit 1; done
fig2: fig-train-A
	$(DOUGH) compare fig2_planners --executor $(EXECUTOR)
fig3a: fig-train-A fig-train-C
	$(DOUGH) compare fig3a_fixed_vs_iterative --executor $(EXECUTOR)
fig3b: fig-train-A fig-train-C fig-palpate
	$(DOUGH) compare fig3b_stiffness_init --executor $(EXECUTOR)
fig4: fig3a fig3b
	$(DOUGH) compare fig4_actions
fig-report: fig2 fig4 fig-palpate
	$(BIN)/python -m dough_cli.experiments.report

clean:
	rm -rf $(VENV) .pytest_cache
