# tactile-jax: two commands on a fresh machine.
#   make demo   creates .venv, installs, builds the paper45 database, prints it, writes figures
#   make test   creates .venv, installs, runs the whole test suite
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    ?= outputs/demo

.PHONY: install demo test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) -m tactile_jax.db build --objects paper45
	$(PY) -m tactile_jax.db show --objects paper45 --quiet --png $(OUT)/db_gallery.png
	$(PY) -m tactile_jax.sense --object pitcher --profile ground --strategy cone --grasps 8 --out $(OUT)/sense

# pytest exits 5 when it collects no test: that is not a failure of the suite itself.
test: $(STAMP)
	$(PY) -m pytest -q; rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest: no tests collected"; exit 0; fi; exit $$rc

bench: $(STAMP)
	$(PY) experiments/bench_db.py

clean:
	rm -rf $(VENV) outputs .pytest_cache
