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

# The main job on the bundled example: a CAD-like part made by imdnet.shapes, with synthetic noise (b = 0.3),
# denoised by the shipped default model; writes the mesh, a before/after PNG and a JSON report to demo_out/.
# `imd warmup` compiles the numba kernels first (~30 s once per install; a no-op afterwards).
demo: $(STAMP)
	$(VENV)/bin/imd info
	$(VENV)/bin/imd warmup
	$(PY) examples/201_noisy_example.py demo_out
	$(VENV)/bin/imd denoise demo_out/example_noisy.ply -o demo_out/example_denoised.ply \
		--gt demo_out/example_clean.ply --render demo_out/example_denoised.png --report demo_out/report.json

bench: $(STAMP)
	@for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) demo_out .pytest_cache .ruff_cache
