# tactile-jax: two commands on a fresh machine.
#   make demo      creates .venv, installs, builds the paper45 database, runs a short BRICPPF
#                  experiment (4 objects x 8 runs x 10 steps, ~7 min on 2 CPU cores), prints the
#                  recognition table and writes the figure to outputs/demo
#   make test      creates .venv, installs, runs the test suite (the tiny configuration, minutes)
#   make test-slow the expensive acceptance checks (45 objects, figure commands at scale=small)
#   make figures   every paper figure (13-20, A1); SCALE=small for minutes on a CPU, SCALE=medium
#                  for a CPU comparison with the paper (5 runs x 10 steps)
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    ?= outputs/demo
SCALE  ?= paper
# pytest workers (pytest-xdist): one work unit per test file, or per group of files that share
# compiled programs (tests/conftest.py), so module fixtures are built once
WORKERS ?= 2
FIGURES := fig13 fig13_paper fig14 fig15 fig16 fig17 fig18 fig19 fig20 figA1 underwater6

.PHONY: install demo test test-slow figures bench clean lock

# constraints.txt holds the exact versions the suite was last run with, so that a new upstream
# release (mujoco 4.1 broke mujoco-mjx 3.17 this way) cannot change a fresh install under CI.
# The venv's own pip is new enough for this install (no self-upgrade). The packages are
# byte-compiled at install: with PYTHONDONTWRITEBYTECODE set (as on CI) an uncompiled install
# would compile every imported module again in each of the suite's ~20 Python processes.
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -c constraints.txt -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) -m tactile_jax.db build --objects paper45
	$(PY) -m tactile_jax.db show --objects paper45 --quiet --png $(OUT)/db_gallery.png
	$(PY) -m experiments.run experiment=demo hydra.run.dir=$(OUT)

figures: $(STAMP)
	for f in $(FIGURES); do $(PY) -m experiments.run experiment=$$f scale=$(SCALE) || exit 1; done

# make test: every kernel against its oracle and each estimator, the hydra entry point, resume,
# the bad-input table and the notebooks on the shared tiny configuration. make test-slow: the expensive
# acceptance checks (all 45 objects, 1 vs 4 devices, the figure commands at scale=small), marked slow.
# pytest exits 5 when it collects no test: that is not a failure of the suite itself.
# make test compiles at LLVM's lowest optimisation level: its tiny configuration is compile-bound,
# and the CPU programs compile much faster while its short runs barely slow down (measured in
# experiments/results/compile.md). test-slow's paper-sized runs, and users' programs, keep XLA's
# default. Subprocesses of the tests inherit the flag.
PYTEST = $(PY) -m pytest -q -n $(WORKERS) --dist loadgroup --no-loadscope-reorder
test: $(STAMP)
	XLA_FLAGS="$(strip $(XLA_FLAGS) --xla_backend_optimization_level=0)" $(PYTEST) -m "not slow"; rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest: no tests collected"; exit 0; fi; exit $$rc

test-slow: $(STAMP)
	$(PYTEST) -m slow; rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest: no tests collected"; exit 0; fi; exit $$rc

bench: $(STAMP)
	$(PY) experiments/bench_db.py

# re-resolve the newest versions pyproject.toml allows, then record them in constraints.txt
lock:
	rm -rf .venv-lock && $(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python -m pip install -q --upgrade pip
	.venv-lock/bin/python -m pip install -q -e ".[test]"
	{ sed -n '1,2p' constraints.txt; .venv-lock/bin/python -m pip freeze --exclude-editable | grep -v -i '^tactile'; } > constraints.new
	mv constraints.new constraints.txt && rm -rf .venv-lock

clean:
	rm -rf $(VENV) outputs .pytest_cache
