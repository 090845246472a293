# The two commands a new machine needs: `make demo` and `make test`.
# Both create .venv from the lock (requirements.lock: the exact versions the suite passed
# with, with hashes), install the system libraries the headless renderer needs (only
# when missing), then run. `make lock` regenerates the lock from pyproject.toml's ranges.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := requirements.lock
# The resolver `make lock` uses; the lock itself is plain pip requirements with hashes.
UV_VERSION := 0.13.15
TOOLS  := .venv-tools
# Real CMU motion capture, read in place (never copied into the repository).
export REPLAY_MOCAP_DIR ?= $(abspath ../shared/mocap)

.PHONY: demo motion-demo test test-fast lint bench fuzz sysdeps venv lock test-latest test-with clean

# Renders the default scene (scenes/demo.toml) to renders/demo.mp4.
demo: sysdeps venv
	$(BIN)/replay render scenes/demo.toml -o renders/demo.mp4 --force
	@echo "demo video: $(abspath renders/demo.mp4)"

# The motion demo: CMU walk joined to jump (the founding paper's example).
motion-demo: venv
	$(BIN)/python -m replay.motion.demo renders

test: sysdeps lint
	$(BIN)/python -m pytest

# The suite without the tests marked slow (each takes seconds: GL probes in fresh
# processes, rendering through the CLI and the signal tests that start renders, console
# scripts, whole-rig avatar sweeps, the demo's metrics);
# everything else, real mocap, JuPedSim and GL included, still runs. Markers: pyproject.toml.
test-fast: sysdeps lint
	$(BIN)/python -m pytest -m "not slow"

# The fuzz tests (tests/test_fuzz.py) for longer than `make test` runs them, under a
# 4 GiB address-space cap so a runaway allocation fails at once; the counts of what
# happened go to renders/fuzz-report.json (docs/reliability.md records the last run).
FUZZ_EXAMPLES ?= 2000
fuzz: venv
	ulimit -v 4194304 && REPLAY_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) \
		REPLAY_FUZZ_REPORT=$(abspath renders/fuzz-report.json) \
		$(BIN)/python -X faulthandler -m pytest tests/test_fuzz.py -p no:cacheprovider -q
	@cat renders/fuzz-report.json

# Every benchmark, one after the other (about 15 minutes; results: docs/benchmarks.md).
BENCHES := bench_quat bench_bvh bench_bvh_depth bench_fk bench_logs bench_animate bench_skinning bench_building_size \
	bench_render bench_end_to_end bench_parallel bench_startup bench_frame
bench: sysdeps venv
	@for b in $(BENCHES); do echo "== benchmarks/$$b.py"; $(BIN)/python benchmarks/$$b.py || exit 1; done

SOURCES := replay tests benchmarks scenes assets
lint: venv
	$(BIN)/ruff check $(SOURCES)
	$(BIN)/ruff format --check $(SOURCES)
	$(BIN)/mypy

venv: $(STAMP)

# A new venv whenever the lock changes, so nothing outside the lock lingers in it.
$(STAMP): pyproject.toml $(LOCK)
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	touch $@

# Resolve pyproject.toml's ranges (every extra, and the build backend) to the newest
# releases into requirements.lock. Run `make test` afterwards: the lock is what passed.
lock:
	test -x $(TOOLS)/bin/uv || { $(PYTHON) -m venv $(TOOLS) && \
		$(TOOLS)/bin/python -m pip install --quiet uv==$(UV_VERSION); }
	echo 'setuptools>=77' | $(TOOLS)/bin/uv pip compile --quiet pyproject.toml - --all-extras \
		--generate-hashes --universal --python-version 3.11 -o $(LOCK)

# The same suite against the newest releases of everything (not part of CI): the next
# upstream break shows here before users see it. Result: docs/dependencies.md.
test-latest: sysdeps
	$(MAKE) --no-print-directory _suite-in ENV=.venv-latest \
		INSTALL="--upgrade --upgrade-strategy eager -e .[test,bench]"

# The locked suite with some packages swapped, e.g. make test-with PINS='PyOpenGL==3.1.10'.
test-with: sysdeps
	@test -n "$(PINS)" || { echo "usage: make test-with PINS='PyOpenGL==3.1.10'"; exit 2; }
	$(MAKE) --no-print-directory _suite-in ENV=.venv-with \
		INSTALL="--require-hashes --no-deps -r $(LOCK)" AFTER="$(PINS)"

_suite-in:
	rm -rf $(ENV)
	$(PYTHON) -m venv $(ENV)
	$(ENV)/bin/python -m pip install --quiet --upgrade pip
	$(ENV)/bin/python -m pip install --quiet $(INSTALL)
	if [ -n "$(AFTER)" ]; then $(ENV)/bin/python -m pip install --quiet $(AFTER); fi
	$(ENV)/bin/python -m pip install --quiet --no-deps -e .
	$(ENV)/bin/python -m pip check
	$(ENV)/bin/python -m pip freeze --exclude-editable > $(ENV)/versions.txt
	@echo "versions: $(ENV)/versions.txt"; grep -i -E '^(pyopengl|pyrender2|numpy|trimesh)==' $(ENV)/versions.txt
	$(ENV)/bin/ruff check $(SOURCES)
	$(ENV)/bin/python -m pytest

# Headless GL for pyrender: OSMesa (the default backend) and Mesa EGL (the option), and
# Debian's chromium for the viewer's browser tests. apt-get runs only when one is missing.
GL_LIBS := libOSMesa.so:libosmesa6 libEGL.so.1:libegl1 libEGL_mesa.so.0:libegl-mesa0
sysdeps:
	@missing=""; for pair in $(GL_LIBS); do lib=$${pair%%:*}; pkg=$${pair##*:}; \
		ldconfig -p 2>/dev/null | grep -q "$$lib" || missing="$$missing $$pkg"; done; \
	if [ -n "$$missing" ]; then echo "installing$$missing (headless OpenGL)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
		apt-get install -y -qq --no-install-recommends $$missing; fi
	@# Headless Chromium for the viewer's browser tests (Playwright drives Debian's build).
	@test -x /usr/bin/chromium || { echo "installing chromium (browser tests)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
		apt-get install -y -qq --no-install-recommends chromium; }

clean:
	rm -rf $(VENV) .venv-latest .venv-with $(TOOLS) .pytest_cache .hypothesis .ruff_cache .mypy_cache
