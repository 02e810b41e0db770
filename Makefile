# Every target installs what is missing first (scripts/setup.sh is idempotent).
PY := .venv/bin/python
SEED ?=
WORKERS ?= 2
DATA ?= data
# test processes (pytest-xdist; 0: in this process). Whole files go to one process (--dist loadfile): a module's
# fixtures (one Ray instance, one wheel build) are made once per run, not once per process
TEST_WORKERS ?= 2

.PHONY: install test test-perf test-all demo datasets datasets-noisy static dynamic measurements experiments authors-oracle real-streams bench lint \
	assets clean docs

install:
	@bash scripts/setup.sh

test: install
	LP_NUM_THREADS=1 $(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile

test-perf: install  # timing assertions (excluded from `make test`): run on an idle machine
	$(PY) -m pytest -m perf

test-all: install
	$(PY) -m pytest -m ""

lint: install
	$(PY) -m ruff check .

demo: install
	DEMO=$(DATA)/demo bash scripts/demo.sh

datasets: install static dynamic

static: install
	LP_NUM_THREADS=1 $(PY) -m synth generate synth_hope_static --out $(DATA)/SynthHOPEStatic \
		$(if $(SEED),--seed $(SEED)) --workers $(WORKERS)
	$(PY) -m synth validate $(DATA)/SynthHOPEStatic --workers $(WORKERS)

dynamic: install
	LP_NUM_THREADS=1 $(PY) -m synth generate synth_hope_dynamic --out $(DATA)/SynthHOPEDynamic \
		$(if $(SEED),--seed $(SEED)) --workers $(WORKERS)
	$(PY) -m synth validate $(DATA)/SynthHOPEDynamic --workers $(WORKERS)

# The same datasets through an imperfect camera (scene.sensor: RGB and RealSense-like depth noise)
datasets-noisy: install
	@for d in static dynamic; do n=$$(echo $$d | sed 's/^./\U&/'); \
		LP_NUM_THREADS=1 $(PY) -m synth generate synth_hope_$${d}_noisy --out $(DATA)/SynthHOPE$${n}Noisy \
			$(if $(SEED),--seed $(SEED)) --workers $(WORKERS) || exit $$?; \
		$(PY) -m synth validate $(DATA)/SynthHOPE$${n}Noisy --workers $(WORKERS) || exit $$?; done

MEAS := $(DATA)/measurements

measurements: install
	@for d in SynthHOPEStatic SynthHOPEDynamic; do \
		test -d $(DATA)/$$d || { echo "$(DATA)/$$d is missing: run make datasets"; exit 2; }; \
		$(PY) -m synth measure $(DATA)/$$d --profile cosypose --out $(MEAS) --quiet; done

# Writes results/ only (tables, results/tuned/*.yaml, figures: a rerun on the same data rewrites them byte for
# byte); the simulated estimates of every profile and seed go to $(MEAS) (the first seed, as `make measurements`)
# and $(MEAS)/seedS, runs, row CSVs, videos and the cache to $(DATA)/experiments. Never writes into the package.
SEEDS ?= 0 1 2

experiments: install
	@test -f $(DATA)/SynthHOPEStatic/test_targets_bop19.json || $(MAKE) static
	@test -f $(DATA)/SynthHOPEDynamic/test_targets_bop19.json || $(MAKE) dynamic
	$(PY) -m research --static $(DATA)/SynthHOPEStatic --dynamic $(DATA)/SynthHOPEDynamic \
		--measurements $(MEAS) --seeds $(SEEDS) --out results --work $(DATA)/experiments --workers $(WORKERS)
	@if test -f $(AUTHORS_SRC)/sam/SamWrapper.py; then $(MAKE) real-streams; \
		else echo "results/real_streams.md not regenerated: no authors' checkout at AUTHORS_SRC=$(AUTHORS_SRC)"; fi
	$(PY) -m research.report results --out results/report  # the committed page (no videos: they are not in git)
	$(PY) -m research.report results --out $(DATA)/experiments/report --videos $(DATA)/experiments  # with the videos

# The authors' tracker (their sam/, from AUTHORS_SRC; never copied here) and the project's on the same estimates
# ($(MEAS), as `make measurements` writes them): held-out fronts, points and the ablation on the tuning scenes,
# into results/authors_oracle.{md,json} and results/figures/authors_oracle_*.png; runs and sweeps in
# $(DATA)/authors_oracle (kept per estimates: a rerun on new estimates tracks again).
AUTHORS_SRC ?= ../shared/reference/authors-temporal-pose

authors-oracle: install
	LP_NUM_THREADS=1 $(PY) -m research.authors_oracle --authors-src $(AUTHORS_SRC) \
		--static $(DATA)/SynthHOPEStatic --dynamic $(DATA)/SynthHOPEDynamic --measurements $(MEAS) \
		--out results --work $(DATA)/authors_oracle

# Valid-output id changes, flicker, coverage and jitter of both trackers on the authors' real CosyPose streams
# (their robotic_experiment/ros_cosy_tracking/data, under AUTHORS_SRC; no ground truth): results/real_streams.md
# and .json, about 20 s; part of `make experiments` when AUTHORS_SRC is there.
real-streams: install
	$(PY) -m research.real_stream_stability --authors-src $(AUTHORS_SRC) --out results/real_streams.md

bench: install
	$(PY) benchmarks/bench_render.py

assets: install
	$(PY) -m synth build-assets

clean:
	rm -rf $(DATA)/demo .pytest_cache .ruff_cache build *.egg-info

docs: install  # docs/config.md from the config models (tests/test_config_docs.py checks it is current)
	$(PY) scripts/config_docs.py

.PHONY: robot-demo robot-results robot-training
robot-demo: install  # the closed-loop Panda tracking experiment (per-frame, jump-limited, tracker, ground truth), ~2 min
	LP_NUM_THREADS=1 $(PY) -m pandaloop run panda_tracking --out $(DATA)/robot-demo --overwrite

ROBOT_HELDOUT := $(shell seq 0 19)  # the first 10 of them the Panda can reach
ROBOT_TRAIN := $(shell seq 100 119)  # the first 10 of them the Panda can reach
robot-results: install  # results/robot_seeds.md: the closed loop on the held-out seeds (median, IQR), ~10-25 min
	PYTHONPATH=. LP_NUM_THREADS=1 $(PY) scripts/robot_results.py --seeds $(ROBOT_HELDOUT) --count 10 --out $(DATA)/robot-seeds \
		--table results/robot_seeds.md --figures results/robot_figures

robot-training: install  # results/robot_training.md: the tracker's robot settings chosen on training seeds (the first 10 reachable of 100-119)
	PYTHONPATH=. LP_NUM_THREADS=1 $(PY) scripts/robot_results.py --train --seeds $(ROBOT_TRAIN) --count 10 \
		--out $(DATA)/robot-train --table results/robot_training.md
