# The two set-up commands are `make demo` and `make test`; both run `setup`
# first, which creates .venv (pinned SUMO/libsumo from PyPI) when missing.
SHELL := /bin/bash
CARGO ?= cargo
TARGET_DIR := $(or $(CARGO_TARGET_DIR),target)
B4C := $(TARGET_DIR)/release/b4c
OUT ?= out

.PHONY: setup setup-ray setup-torch build demo test bench bench-torch soak clean-out

setup:
	@bash scripts/setup-venv.sh

# Ray for distributed generation (scripts/ray_generate.py), in its own
# .venv-ray from the pinned requirements-ray.txt; a no-op once made.
setup-ray:
	@bash scripts/setup-ray-venv.sh

# PyTorch for the reference epoch of `make bench-torch`, in its own
# .venv-torch from the pinned requirements-torch.txt; a no-op once made.
setup-torch:
	@bash scripts/setup-torch-venv.sh

build: setup
	$(CARGO) build --release --locked

# The main job: import every real event as an MCAP episode, check the
# extractor against the published folds from those episodes, make the
# drive-grouped folds; then simulate the default scenario (traffic, ego,
# driver's head, cabin camera) and run the shipped anticipator online over
# its episodes (precision, recall, time-to-maneuver against ground truth).
demo: build
	$(B4C) import brain4cars --out $(OUT)/episodes
	$(B4C) features check --episodes $(OUT)/episodes
	$(B4C) split --episodes $(OUT)/episodes --out $(OUT)/split.json
	$(B4C) run --out $(OUT)/run.mcap
	@echo "The shipped anticipator online over the simulated drive's episodes:"
	$(B4C) eval --run $(OUT)/run.mcap

# setup and setup-ray have just made .venv and .venv-ray, so the tests that
# need them must not skip (tests/common/require.rs); the data is required
# only where the caller says so (.ci/run does).
test: setup setup-ray
	B4C_REQUIRE_SUMO=1 B4C_REQUIRE_RAY=1 $(CARGO) test --workspace --locked

bench: build
	$(B4C) run --bench --repeat 5 --out $(OUT)/bench-run.mcap
	$(B4C) bench train
	$(B4C) bench infer
	$(B4C) bench generate

# A full-batch F-RNN-EL epoch of b4c and of PyTorch (scripts/torch_epoch.py)
# side by side, back to back, same threads (THREADS=2, REPEATS=5). Not in CI.
bench-torch: setup-torch
	$(CARGO) build --release --locked
	B4C=$(B4C) bash scripts/bench-torch.sh

# Long checks, not in CI: 108 drives over every network kind and many
# seeds against the ground-truth and safety bounds, then resident memory
# over a 1-hour drive and a 7,000-episode generate (`b4c bench memory`).
soak: build
	$(B4C) suite run scenarios/suites/soak.toml --jobs 2
	$(B4C) bench memory --scratch $(OUT)

clean-out:
	rm -rf $(OUT)
