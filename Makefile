# GraspLook — `make demo` runs the daemon in mock-hardware mode, `make test` runs the tests.
# Each target installs what it needs into .venv by itself.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
ARTIFACTS ?= artifacts

.PHONY: demo test test-stalls test-wan test-fast lint venv system-deps bench schema model model-gpu fuzz soak clean help

help:
	@echo "make demo    - serve --mock with a mock haptic operator (Ctrl-C stops)"
	@echo "make test    - lint, then the whole test suite (installs what it needs)"
	@echo "make test-stalls - the same under emulated host stalls (scripts/host_stalls.py: cgroup freezer, root)"
	@echo "make test-wan - the remote (WebRTC) tests under every network profile: lan, metro, continental, poor (root)"
	@echo "make lint    - ruff (pyflakes, pycodestyle, isort, bugbear) and mypy, as configured in pyproject.toml"
	@echo "make bench   - the benchmarks in bench/, figures printed"
	@echo "make schema  - export the twin message JSON Schema to docs/schema/"
	@echo "make model   - train the shipped CPU detector (see docs/vision-training.md)"
	@echo "make model-gpu - the paper's ResNet-101 recipe on a CUDA GPU, time-bounded"
	@echo "make fuzz / make soak - long reliability runs (docs/reliability.md)"

# torch and torchvision alone take 5.6 GB in .venv (PyPI's x86_64 build carries CUDA) and pip
# unpacks them in $$TMPDIR first: say so plainly before pip fails half-way with ENOSPC.
# scripts/install_venv.py installs with uv (pip's own settings passed on; pip where uv fails,
# or with GRASPLOOK_PIP=1).
INSTALL_NEEDS_GB ?= 8

$(STAMP): pyproject.toml
	@test -x $(PY) || sh scripts/check_disk.sh $(INSTALL_NEEDS_GB) . "$${TMPDIR:-/tmp}"
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) scripts/install_venv.py $(PY) -e '.[test,foxglove,lerobot]'
	touch $(STAMP)

venv: $(STAMP)

# Debian's Chromium and its driver (browser viewer tests), Mono's C# compiler (the Unity
# kit compile check) and coturn (the TURN relay of tests/remote). Without them those tests are
# skipped, with the reason.
system-deps:
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1 \
	    || ! command -v mcs >/dev/null 2>&1 || ! command -v turnserver >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver mono-mcs coturn >/dev/null) \
	      || echo "warning: could not install chromium/mono-mcs/coturn; those tests will be skipped"; \
	  else echo "note: chromium, chromedriver, mcs or turnserver not found; those tests will be skipped"; fi; \
	fi

demo: $(STAMP)
	@$(PY) -m grasplook mock haptic --motion survey --loops 0 --delay 3 --re-engage & \
	  HAPTIC=$$!; trap "kill $$HAPTIC 2>/dev/null" EXIT INT TERM; \
	  $(PY) -m grasplook serve --mock

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m mypy

# Two pytest-xdist workers where there are two CPUs or more, one process on one CPU: a module at
# a time each, the browser modules in one lane, the longest first (tests/run_order.py). On 2 vCPUs
# two workers took 464 s against 695 s in one process (docs/benchmarks.md, "Install and the test
# suite"). TEST_WORKERS=N runs N workers, TEST_WORKERS=0 one process.
TEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 1); [ "$$n" -ge 2 ] && echo 2 || echo 0)
PARALLEL := $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder)

test: $(STAMP) system-deps lint
	mkdir -p $(ARTIFACTS)
	$(PY) -m pytest -q -p no:cacheprovider $(PARALLEL) --junitxml=$(ARTIFACTS)/junit.xml

# The suite under emulated host stalls: the whole test process tree frozen for 100-300 ms at
# random intervals (scripts/host_stalls.py; STALLS= passes its options, e.g. STALLS="--seed 3").
STALLS ?=
test-stalls: $(STAMP) system-deps lint
	mkdir -p $(ARTIFACTS)
	$(PY) scripts/host_stalls.py $(STALLS) --log $(ARTIFACTS)/host-stalls.jsonl -- \
	  $(PY) -m pytest -q -p no:cacheprovider --junitxml=$(ARTIFACTS)/junit.xml

# The remote e2e suite and the test network's own measurements under every profile
# (tests/remote, tests/net: namespaces, veth, tbf and the impairment stage; root). `make test`
# runs the remote suite under `continental` only.
WAN_PROFILES ?= lan metro continental poor
test-wan: $(STAMP) system-deps
	mkdir -p $(ARTIFACTS)
	WAN_PROFILES="$(WAN_PROFILES)" $(PY) -m pytest -q -p no:cacheprovider tests/net tests/remote \
	  --junitxml=$(ARTIFACTS)/junit-wan.xml

test-fast: $(STAMP)
	$(PY) -m pytest -q -x -m "not slow and not browser"

bench: $(STAMP)
	for b in bench/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

schema: $(STAMP)
	$(PY) -m grasplook.twin.schema docs/schema/twin.schema.json

# Rebuild the shipped CPU detector (docs/vision-training.md, "Reproducing the shipped model"):
# stage 1 is the cpu-base model (8000 images seed 0, 750 iterations from scratch, ~45 min),
# skipped when MODEL_BASE names an existing weights file; stage 2 fine-tunes it with the cpu
# preset for MODEL_ITERATIONS (3500 images seed 1; 1200 iterations, ~45-90 min on a 2-core
# machine); stage 3 fine-tunes that on composites and mock-camera frames together (6000
# images seed 2 + 2000 frames of `dataset scene`; MODEL_MIX_ITERATIONS, inputs up to 456 px
# wide; ~95 min here); stage 4 continues that on the same data for MODEL_MORE_ITERATIONS at
# half the learning rate (~70 min here); stage 5 continues that at larger inputs (320 px short
# side, 288..352 drawn per image, up to 570 px wide) for MODEL_BIG_ITERATIONS (~90 min here);
# stage 6 adds the stride-4 mask level (mask_fine_level) and continues that at lr 0.003 for
# MODEL_FINE_ITERATIONS (~85 min here); stage 7 continues that at 384 px inputs (352..416
# drawn per image, up to 684 px wide) for MODEL_WIDE_ITERATIONS (~85 min here); all log the
# held-out curve on 60 images of seed 8.
# Then the mask threshold: swept on 300 images of seed 9 (MODEL_CALIB), the chosen one
# (MODEL_MASK_THRESHOLD) stored by the export; and the evaluation on a test set with a seed
# no stage used (seed 7).
MODEL_BASE ?= runs/cpu-base/model.pt
MODEL_DATA ?= runs/synth-s1
MODEL_RUN ?= runs/cpu
MODEL_ITERATIONS ?= 1200
MODEL_MIX_DATA ?= runs/synth-s2
MODEL_SCENE ?= runs/scene-s0
MODEL_MIX_RUN ?= runs/cpu-mix
MODEL_MIX_ITERATIONS ?= 1200
MODEL_MORE_RUN ?= runs/cpu-more
MODEL_MORE_ITERATIONS ?= 800
MODEL_BIG_RUN ?= runs/cpu-320
MODEL_BIG_ITERATIONS ?= 850
MODEL_FINE_RUN ?= runs/cpu-fine
MODEL_FINE_ITERATIONS ?= 700
MODEL_WIDE_RUN ?= runs/cpu-384
MODEL_WIDE_ITERATIONS ?= 500
MODEL_CALIB ?= runs/calib-s9
MODEL_MASK_THRESHOLD ?= 0.4
MODEL_TEST ?= runs/synth-test-s7
MODEL_CURVE ?= runs/heldout-s8
MODEL_OUT ?= grasplook/data/models/cpu_mobilenet.pt
CURVE = --eval-data $(MODEL_CURVE) --eval-every 300 --eval-images 60
CURVE_MORE = --eval-data $(MODEL_CURVE) --eval-every 200 --eval-images 60
CURVE_BIG = --eval-data $(MODEL_CURVE) --eval-every 175 --eval-images 60
runs/cpu-base/model.pt: | $(STAMP)
	nice -n 15 $(PY) -m grasplook dataset generate --out runs/synth8k --images 8000 --seed 0
	nice -n 15 $(PY) -m grasplook train --data runs/synth8k --out runs/cpu-base --preset cpu-base --threads 1

model: $(STAMP) $(MODEL_BASE)
	nice -n 15 $(PY) -m grasplook dataset generate --out $(MODEL_DATA) --images 3500 --seed 1 --train-fraction 1.0 --workers 2
	nice -n 15 $(PY) -m grasplook dataset generate --out $(MODEL_CURVE) --images 60 --seed 8 --train-fraction 0 --workers 2
	nice -n 15 $(PY) -m grasplook train --data $(MODEL_DATA) --out $(MODEL_RUN) --preset cpu --iterations $(MODEL_ITERATIONS) \
	  --init-weights $(MODEL_BASE) --threads 2 $(CURVE)
	nice -n 15 $(PY) -m grasplook dataset generate --out $(MODEL_MIX_DATA) --images 6000 --seed 2 --train-fraction 1.0 --workers 2
	nice -n 15 $(PY) -m grasplook dataset scene --out $(MODEL_SCENE) --images 2000 --seed 0 --workers 2
	nice -n 15 $(PY) -m grasplook train --data $(MODEL_MIX_DATA) --data $(MODEL_SCENE) --out $(MODEL_MIX_RUN) --preset cpu \
	  --iterations $(MODEL_MIX_ITERATIONS) --set max_size=456 --init-weights $(MODEL_RUN)/model.pt --threads 2 $(CURVE)
	nice -n 15 $(PY) -m grasplook train --data $(MODEL_MIX_DATA) --data $(MODEL_SCENE) --out $(MODEL_MORE_RUN) --preset cpu \
	  --iterations $(MODEL_MORE_ITERATIONS) --set max_size=456 --set lr=0.01 --set warmup_iters=30 \
	  --init-weights $(MODEL_MIX_RUN)/model.pt --threads 2 $(CURVE_MORE)
	nice -n 15 $(PY) -m grasplook train --data $(MODEL_MIX_DATA) --data $(MODEL_SCENE) --out $(MODEL_BIG_RUN) --preset cpu \
	  --iterations $(MODEL_BIG_ITERATIONS) --set min_size=320 --set max_size=570 --set train_min_sizes=288,320,352 \
	  --set lr=0.01 --set warmup_iters=30 --init-weights $(MODEL_MORE_RUN)/model.pt --threads 2 $(CURVE_BIG)
	nice -n 15 $(PY) -m grasplook train --data $(MODEL_MIX_DATA) --data $(MODEL_SCENE) --out $(MODEL_FINE_RUN) --preset cpu \
	  --iterations $(MODEL_FINE_ITERATIONS) --set min_size=320 --set max_size=570 --set train_min_sizes=288,320,352 \
	  --set lr=0.003 --set warmup_iters=30 --set mask_fine_level=true --init-weights $(MODEL_BIG_RUN)/model.pt \
	  --threads 2 $(CURVE_MORE)
	nice -n 15 $(PY) -m grasplook train --data $(MODEL_MIX_DATA) --data $(MODEL_SCENE) --out $(MODEL_WIDE_RUN) --preset cpu \
	  --iterations $(MODEL_WIDE_ITERATIONS) --set min_size=384 --set max_size=684 --set train_min_sizes=352,384,416 \
	  --set lr=0.003 --set warmup_iters=30 --set mask_fine_level=true --init-weights $(MODEL_FINE_RUN)/model.pt \
	  --threads 2 $(CURVE_MORE)
	nice -n 15 $(PY) -m grasplook dataset generate --out $(MODEL_CALIB) --images 300 --seed 9 --train-fraction 0 --workers 2
	$(PY) -m grasplook evaluate --data $(MODEL_CALIB) --weights $(MODEL_WIDE_RUN)/checkpoint.pt --threads 2 \
	  --mask-sweep 0.3,0.35,0.4,0.45,0.5 --out $(MODEL_WIDE_RUN)/calib
	$(PY) -m grasplook export --checkpoint $(MODEL_WIDE_RUN)/checkpoint.pt --out $(MODEL_OUT) --score-threshold 0.5 \
	  --mask-threshold $(MODEL_MASK_THRESHOLD)
	nice -n 15 $(PY) -m grasplook dataset generate --out $(MODEL_TEST) --images 1000 --seed 7 --train-fraction 0 --workers 2
	$(PY) -m grasplook evaluate --data $(MODEL_TEST) --weights $(MODEL_OUT) --out $(MODEL_WIDE_RUN)/eval --threads 2 \
	  --mask-sweep 0.5

# The paper's recipe on one CUDA GPU (ResNet-101-FPN, lr 0.002, batch 4, float16 autocast):
# 8000 images on every core, then training bounded to GPU_MINUTES (the full 10k iterations
# take longer; re-running resumes from runs/paper/checkpoint.pt), then the test split.
GPU_MINUTES ?= 7
model-gpu: $(STAMP)
	$(PY) -m grasplook dataset generate --out runs/synth8k --images 8000 --seed 0 --workers $$(nproc) --quiet
	$(PY) -m grasplook train --data runs/synth8k --out runs/paper --preset paper --device cuda --threads 4 --max-minutes $(GPU_MINUTES) --quiet
	$(PY) -m grasplook evaluate --data runs/synth8k --weights runs/paper/model.pt --out runs/paper/eval --device cuda --max-images 500 --quiet

fuzz: $(STAMP)
	$(PY) scripts/fuzz.py

soak: $(STAMP)
	$(PY) scripts/soak.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache $(ARTIFACTS)
