# Every target installs what is missing first (scripts/setup.sh is idempotent).
PY := .venv/bin/python
SEED ?=
WORKERS ?= 2
DATA ?= data

.PHONY: install test test-all demo datasets static dynamic bench lint assets clean

install:
	@bash scripts/setup.sh

test: install
	LP_NUM_THREADS=1 $(PY) -m pytest

test-all: install
	$(PY) -m pytest -m ""

lint: install
	$(PY) -m ruff check .

demo: install
	LP_NUM_THREADS=1 $(PY) -m synth demo --out $(DATA)/demo

datasets: install static dynamic

static: install
	LP_NUM_THREADS=1 $(PY) -m synth generate configs/synth_hope_static.yaml --out $(DATA)/SynthHOPEStatic \
		$(if $(SEED),--seed $(SEED)) --workers $(WORKERS)
	$(PY) -m synth validate $(DATA)/SynthHOPEStatic --workers $(WORKERS)

dynamic: install
	LP_NUM_THREADS=1 $(PY) -m synth generate configs/synth_hope_dynamic.yaml --out $(DATA)/SynthHOPEDynamic \
		$(if $(SEED),--seed $(SEED)) --workers $(WORKERS)
	$(PY) -m synth validate $(DATA)/SynthHOPEDynamic --workers $(WORKERS)

bench: install
	$(PY) benchmarks/bench_render.py

assets: install
	$(PY) -m synth build-assets

clean:
	rm -rf $(DATA)/demo .pytest_cache .ruff_cache build *.egg-info
