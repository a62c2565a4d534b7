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
# made again (collect, train, calibrate, every experiment, REPORT.md). EXECUTOR=serial to compare.
EXECUTOR ?= process
DOUGH := $(BIN)/dough
# The two collects are independent and run side by side (one per core); the palpations share
# data/calibration/stiffness.json, so they run one after another.
figures: install
	rm -rf data/sim data/models data/calibration results
	$(DOUGH) collect --dough A --session A-paper & a=$$!; \
	$(DOUGH) collect --dough C --session C-paper; c=$$?; wait $$a && test $$c -eq 0
	$(DOUGH) train --dough A
	$(DOUGH) train --dough C
	$(DOUGH) calibrate-stiffness --force-model
	for d in C W2 B W4 A; do $(DOUGH) calibrate-stiffness --dough $$d || exit 1; done
	$(DOUGH) compare fig2_planners --executor $(EXECUTOR)
	$(DOUGH) compare fig3a_fixed_vs_iterative --executor $(EXECUTOR)
	$(DOUGH) compare fig3b_stiffness_init --executor $(EXECUTOR)
	$(DOUGH) compare fig4_actions
	$(BIN)/python -m dough_cli.experiments.report

clean:
	rm -rf $(VENV) .pytest_cache
