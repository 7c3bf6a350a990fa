VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# pytest workers: one per core (pytest-xdist); `make test WORKERS=0` runs in one process
WORKERS ?= auto
# one BLAS thread per test process: the workers already fill the cores (two BLAS threads per
# worker on 2 cores made the eigenvalue-heavy tests ~25 % slower)
SINGLE_BLAS := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1

.PHONY: demo test test-slow bench diagrams clean

$(STAMP): pyproject.toml
	@$(PY) -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null || { \
	  python=$$(./scripts/find-python) && rm -rf $(VENV) && $$python -m venv $(VENV); }
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/quad-drake fly iv --controller combined --html --out out/iv > /dev/null
	@echo "mission iv (combined controller): out/iv/summary.json, out/iv/replans.png, out/iv/replay.html"

test: $(STAMP)
	$(VENV)/bin/lint-imports
	$(SINGLE_BLAS) $(PY) -m pytest -q -n $(WORKERS) --dist worksteal --durations=15

test-slow: $(STAMP)
	$(SINGLE_BLAS) $(PY) -m pytest -q -n $(WORKERS) -m slow --durations=15

bench: $(STAMP)
	$(VENV)/bin/quad-drake bench

diagrams: $(STAMP)
	$(VENV)/bin/quad-drake diagrams

clean:
	rm -rf out .pytest_cache
