# pegrl: the two commands of a fresh clone are `make run` and `make test`.
CARGO ?= cargo
BIN := target/release/pegrl
export OPENBLAS_NUM_THREADS := 1

.PHONY: setup build run test smoke bench study robustness media clean-mujoco

# Fetch libmujoco 3.17.0 from the PyPI wheel into third_party/ (a no-op when present).
setup:
	@bash scripts/fetch-mujoco.sh

build: setup
	$(CARGO) build --release

# Evaluate the shipped UR5e checkpoint on the 100 fixed starts, then the whole study (the
# five transfer scenarios and the scripted baselines) and the robustness variants; tables and
# charts in results/.
run: build
	$(BIN) eval --robot ur5e
	@if [ -f checkpoints/panda.mpk ] && [ -f checkpoints/panda_from_ur5e.mpk ]; then $(BIN) study && $(BIN) robustness; \
	else echo "checkpoints/panda.mpk or panda_from_ur5e.mpk missing: study and robustness skipped"; fi

# All tests (release: several of them train or simulate), formatting and lints.
test: setup
	$(CARGO) test --release
	$(CARGO) fmt --check
	$(CARGO) clippy --release --all-targets -- -D warnings

# End-to-end smoke training: train → checkpoint → eval → fine-tune on the other robot → eval.
smoke: build
	bash scripts/smoke.sh

bench: build
	$(BIN) bench

study: build
	$(BIN) study

robustness: build
	$(BIN) robustness

# The README's GIFs and trace plots of the shipped agents (docs/media/).
media: build
	bash scripts/render-readme.sh

clean-mujoco:
	rm -rf third_party/mujoco
