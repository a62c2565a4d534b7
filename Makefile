PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install install-hardware test test-distributed lint docs bench figures models spread clean

install: $(STAMP)

# The venv gets its pip from the host's pip when there is one (`--python`, pip >= 22.3): ensurepip
# would install an old pip and setuptools only to replace them. The build backend (pyproject's
# setuptools>=77) is installed here once, so pip builds the editable wheel without creating an
# isolated build environment of its own. pip byte-compiles all it installs on one core; compileall
# does it on every core, leaves out the packages' test suites (a third of the files) and pip and
# setuptools (never imported at run time), and also compiles dough_cli, which an editable install
# leaves as source. Like pip, it skips a file it cannot compile rather than fail the install. The
# simulator's and the planners' numba kernels are compiled here too, into their on-disk cache, so that the first
# `dough` commands (three of them at once in `make figures`) do not each compile them again.
BOOTSTRAP := --quiet --upgrade pip 'setuptools>=77'
$(STAMP): pyproject.toml
	$(PYTHON) -m venv --without-pip $(VENV)
	$(PYTHON) -m pip --python $(BIN)/python install $(BOOTSTRAP) 2>/dev/null \
		|| { $(BIN)/python -m ensurepip --default-pip && $(BIN)/python -m pip install $(BOOTSTRAP); }
	$(BIN)/python -m pip install --quiet --no-compile --no-build-isolation -e '.[dev]'
	-$(BIN)/python -m compileall -qq -j 0 -x 'site-packages/(.*/tests?|pip|setuptools|pkg_resources)/' \
		dough_cli "$$($(BIN)/python -c 'import sysconfig; print(sysconfig.get_path("purelib"))')"
	$(BIN)/python -c 'from dough_cli.backends.sim import warm; warm.warm_up()'
	$(BIN)/python -c 'from dough_cli import planning; planning.warm_up()'
	touch $(STAMP)

# The rig's SDKs (ur-rtde, pyrealsense2 2.54.x with the libusb it needs, pynetft): the hardware
# tests drive them against fakes of the devices, so `make test` installs them too (about 50 MB).
HW_STAMP := $(VENV)/.installed-hardware
install-hardware: $(HW_STAMP)
$(HW_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet --no-compile --no-build-isolation -e '.[dev,hardware]'
	touch $(HW_STAMP)

# Rerun (the `viz` extra, with pyarrow): `make test` installs it too, so the tests of `dough view`
# read recordings back through Rerun's own reader.
VIZ_STAMP := $(VENV)/.installed-viz
$(VIZ_STAMP): $(HW_STAMP)
	$(BIN)/python -m pip install --quiet --no-compile --no-build-isolation -e '.[dev,hardware,viz]'
	touch $(VIZ_STAMP)

test: install-hardware $(VIZ_STAMP)
	$(BIN)/python -m pytest

# The Ray executor (tests marked `distributed`, which `make test` leaves out): installs the
# `distributed` extra (Ray), then runs the executor on a local cluster and on a two-node cluster with
# token authentication that the test starts on this machine and stops again (tests/ray_cluster.py).
DIST_STAMP := $(VENV)/.installed-distributed
$(DIST_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet --no-compile --no-build-isolation -e '.[dev,distributed]'
	touch $(DIST_STAMP)

test-distributed: $(DIST_STAMP)
	$(BIN)/python -m pytest -m distributed

lint: install
	$(BIN)/ruff check dough_cli tests scripts

# The documentation site (mkdocs.yml, docs/) into build/site. --strict fails on a broken link or
# anchor and on a page outside the nav. The CLI reference runs `typer` from the venv, and leaves its
# page empty if that fails, so the build is checked to hold the commands.
DOCS_STAMP := $(VENV)/.installed-docs
$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet --no-compile --no-build-isolation -e '.[dev,docs]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	PATH="$(abspath $(BIN)):$$PATH" $(BIN)/mkdocs build --strict --site-dir build/site
	grep -q 'dough calibrate-stiffness' build/site/cli/index.html

# The roll, the plan, the start-up, the trials, make spread and make models timed against BENCH_BASE, a
# pinned commit checked out beside this tree with git worktree (made once under build/bench/), both in
# the same run and on the same venv (about 40 minutes on 2 cores). The roll and the trials are timed
# twice: each tree at its own sub-step, then both at this tree's (the same presses a roll).
BENCH_BASE ?= ef4e07e
BENCH_TREE := build/bench/$(BENCH_BASE)
bench: install
	@test -d $(BENCH_TREE)/dough_cli || { git worktree prune && git worktree add --detach $(BENCH_TREE) $(BENCH_BASE); }
	$(BIN)/python scripts/bench_roll.py --against $(BENCH_TREE)
	$(BIN)/python scripts/bench_roll.py --against $(BENCH_TREE) --this-substep
	$(BIN)/python scripts/bench_plan.py --against $(BENCH_TREE)
	for m in gp mlp; do $(BIN)/python scripts/bench_plan.py --against $(BENCH_TREE) --model data/models/A-$$m.json \
		--states 5 --rounds 1 --repeats 1 || exit 1; done
	$(BIN)/python scripts/bench_startup.py --against $(BENCH_TREE)
	$(BIN)/python scripts/bench_trials.py --against $(BENCH_TREE)
	$(BIN)/python scripts/bench_trials.py --against $(BENCH_TREE) --this-substep
	$(BIN)/python scripts/bench_make.py --against $(BENCH_TREE)

# The simulator's physics and a Powell plan with numba's JIT off (the same source run as Python;
# tests/test_sim_nojit.py), also part of `make test`.
.PHONY: test-nojit
test-nojit: install
	$(BIN)/python -m pytest tests/test_sim_nojit.py

# Every table and figure of the paper, from nothing: what this target makes (FIGURE_OUTPUTS) is removed
# and made again (collect, train, calibrate, every experiment, REPORT.md); nothing else under data/ and
# results/ is touched (the models and spread results of `make models` and `make spread`, a user's own
# sessions and rolls). DATA and RESULTS move it elsewhere (`make check` does). EXECUTOR=serial JOBS=1
# runs everything in one process at a time, to compare.
# The steps below `figures` form a graph, run JOBS at a time: the stiffnesses are palpated while the
# two doughs are collected. Then one `dough compare` runs the trials of all three experiments in one
# pool of processes (one per core, longest trials first), so no core idles between experiments and
# none is shared by two pools. The palpations share DATA/calibration/stiffness.json, so they run one
# after another.
EXECUTOR ?= process
JOBS ?= 3
DATA ?= data
RESULTS ?= results
DOUGH := $(BIN)/dough
# Each step's wall and CPU time goes to RESULTS/timings.csv (scripts/timed.py), the one place the
# timings of the last run are kept.
TIMED = TIMINGS_FILE=$(RESULTS)/timings.csv $(BIN)/python scripts/timed.py $(subst fig-,,$@) --
EXPERIMENTS := fig2_planners fig3a_fixed_vs_iterative fig3b_stiffness_init fig4_actions
FIGURE_STEPS := fig-collect-A fig-collect-C fig-train-A fig-train-C fig-force fig-palpate \
	fig-identify-A fig-identify-C fig-trials fig-report
FIGURE_OUTPUTS := $(DATA)/sim/A/A-paper $(DATA)/sim/C/C-paper $(DATA)/calibration \
	$(foreach d,A C,$(DATA)/models/$(d).json $(DATA)/models/$(d).report.json) \
	$(foreach e,$(EXPERIMENTS) fig5_force table1_stiffness,$(RESULTS)/$(e)) \
	$(foreach d,A C,$(DATA)/identify/$(d).check.json) $(RESULTS)/REPORT.md $(RESULTS)/timings.csv
.PHONY: $(FIGURE_STEPS) check

figures: install
	rm -rf $(FIGURE_OUTPUTS)
	mkdir -p $(RESULTS)
	TIMINGS_FILE=$(RESULTS)/timings.csv $(BIN)/python scripts/timed.py all -- \
		$(MAKE) --no-print-directory -j$(JOBS) --output-sync=line fig-report

fig-collect-A:
	$(TIMED) $(DOUGH) collect --dough A --session A-paper --data $(DATA)
fig-collect-C:
	$(TIMED) $(DOUGH) collect --dough C --session C-paper --data $(DATA)
fig-train-A: fig-collect-A
	$(TIMED) $(DOUGH) train --dough A --data $(DATA) --force
fig-train-C: fig-collect-C
	$(TIMED) $(DOUGH) train --dough C --data $(DATA) --force
fig-force:
	$(TIMED) $(DOUGH) calibrate-stiffness --force-model --data $(DATA)
fig-palpate: fig-force
	$(TIMED) $(DOUGH) calibrate-stiffness --dough C --dough W2 --dough B --dough W4 --dough A --data $(DATA)
fig-trials: fig-palpate fig-train-A fig-train-C
	$(TIMED) $(DOUGH) compare $(EXPERIMENTS) --executor $(EXECUTOR) --data $(DATA) --results $(RESULTS)
# The identification's targets measured at the committed parameters, for the report's section.
fig-identify-A: fig-force
	$(TIMED) $(DOUGH) identify --dough A --check --data $(DATA)
fig-identify-C: fig-force
	$(TIMED) $(DOUGH) identify --dough C --check --data $(DATA)
fig-report: fig-trials fig-identify-A fig-identify-C
	$(TIMED) $(DOUGH) report --data $(DATA) --results $(RESULTS)

# `make figures` again into build/check, compared file by file with the committed data/ and results/
# (scripts/check_outputs.py): one line per file that differs, ignoring the wall-clock columns and the
# manifests' provenance (commit, time, host, platform, Python, command line). The committed results of
# `make models` and `make spread` are copied in first, as the report reads them, and the records of
# `dough identify`'s studies, which no make target remakes.
CHECK := build/check
check: install
	rm -rf $(CHECK)
	mkdir -p $(CHECK)/data/models $(CHECK)/data/identify $(CHECK)/results
	cp -R results/models results/learning_curve results/spread $(CHECK)/results/
	cp data/identify/*.db data/identify/*.png $(CHECK)/data/identify/
	cp $(filter-out data/models/A.json data/models/A.report.json data/models/C.json \
		data/models/C.report.json,$(wildcard data/models/*.json)) $(CHECK)/data/models/
	$(MAKE) --no-print-directory figures DATA=$(CHECK)/data RESULTS=$(CHECK)/results
	$(BIN)/python scripts/check_outputs.py --made $(CHECK) --committed .

# Beyond the paper, after `make figures` (it needs the collected sessions and A.json,
# C.json): the model zoo of both doughs (poly3, GP, MLP, bootstrap ensemble; poly2 is A.json, C.json),
# poly2 on the first 50 to 400 rolls, both experiments, then REPORT.md with its Models section.
ZOO := poly3 gp mlp ensemble
ROWS := 50 100 200 400
models: install
	rm -rf $(RESULTS)/models $(RESULTS)/learning_curve
	for d in A C; do \
		for m in $(ZOO); do $(DOUGH) train --dough $$d --model $$m --data $(DATA) --force || exit 1; done; \
		for n in $(ROWS); do $(DOUGH) train --dough $$d --max-rows $$n --data $(DATA) --force || exit 1; done; \
	done
	$(DOUGH) compare models learning_curve --executor $(EXECUTOR) --data $(DATA) --results $(RESULTS)
	$(DOUGH) report --data $(DATA) --results $(RESULTS)

# Each model-based claim on other data sets, after `make figures`: SEEDS data sets per dough in all,
# the committed one and doughs A and C collected again with collect seeds 1 to SEEDS - 1, trained,
# fig2_planners, fig3a and fig3b run again with the same trial seeds (about 4.5 minutes a seed on 2
# cores; the experiments on EXECUTOR, e.g. EXECUTOR=ray RAY_ADDRESS=HEAD:6379 for a Ray cluster),
# then REPORT.md with its "Spread over data sets" section (results/spread/claims.csv). The work
# folder is emptied first, so a data set made by older code is never read back.
SEEDS ?= 4
RAY_ADDRESS ?=
spread: $(if $(filter ray,$(EXECUTOR)),$(DIST_STAMP),install)  # Ray's extra when it runs on Ray
	rm -rf build/realisations
	$(BIN)/python scripts/realisations.py --data-sets $(SEEDS) --executor $(EXECUTOR) \
		$(if $(RAY_ADDRESS),--address $(RAY_ADDRESS))
	$(DOUGH) report

clean:
	rm -rf $(VENV) .pytest_cache
