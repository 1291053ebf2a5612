# make demo  : create .venv, install everything, run the main job on the bundled example
# make test  : create .venv, install everything, run ruff and the whole pytest suite
# make bench : run the benchmark scripts and print their tables
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: all demo test lint bench clean

all: test

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) requirements-dev.txt pyproject.toml packages/*/pyproject.toml
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -r requirements-dev.txt
	touch $(STAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# pytest exit 5 means "no tests collected": reported as a failure, never as a pass.
test: $(STAMP) lint
	@$(VENV)/bin/pytest -q $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests (exit 5)" >&2; fi; exit $$rc

demo: $(STAMP)
	$(VENV)/bin/imd info
	$(PY) examples/101_icosphere_atlas.py demo_out -r 4

bench: $(STAMP)
	@for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) demo_out .pytest_cache .ruff_cache
