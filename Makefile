VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# pytest workers: one per core (pytest-xdist); `make test WORKERS=0` runs in one process
WORKERS ?= auto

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
	$(PY) -m pytest -q -n $(WORKERS) --dist worksteal --durations=15

test-slow: $(STAMP)
	$(PY) -m pytest -q -n $(WORKERS) -m slow --durations=15

bench: $(STAMP)
	$(VENV)/bin/quad-drake bench

diagrams: $(STAMP)
	$(VENV)/bin/quad-drake diagrams

clean:
	rm -rf out .pytest_cache
