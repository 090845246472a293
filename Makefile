# The two commands a new machine needs: `make demo` and `make test`.
# Both create .venv, install the project with its extras and the system libraries the
# headless renderer needs (only when missing), then run.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# Real CMU motion capture, read in place (never copied into the repository).
export REPLAY_MOCAP_DIR ?= $(abspath ../shared/mocap)

.PHONY: demo motion-demo test lint bench sysdeps venv clean

# Renders the default scene (scenes/demo.toml) to renders/demo.mp4.
demo: sysdeps venv
	$(BIN)/replay render scenes/demo.toml -o renders/demo.mp4 --force
	@echo "demo video: $(abspath renders/demo.mp4)"

# The motion demo: CMU walk joined to jump (the founding paper's example).
motion-demo: venv
	$(BIN)/python -m replay.demo renders

test: sysdeps venv
	$(BIN)/ruff check replay tests benchmarks scenes assets
	$(BIN)/python -m pytest

# Every benchmark, one after the other (about 15 minutes; results: docs/benchmarks.md).
BENCHES := bench_quat bench_bvh bench_fk bench_logs bench_animate bench_skinning \
	bench_render bench_end_to_end
bench: sysdeps venv
	@for b in $(BENCHES); do echo "== benchmarks/$$b.py"; $(BIN)/python benchmarks/$$b.py || exit 1; done

lint: venv
	$(BIN)/ruff check replay tests benchmarks scenes assets

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,bench]'
	$(BIN)/pip check
	touch $@

# Headless GL for pyrender: OSMesa (the default backend) and Mesa EGL (the option).
# apt-get runs only when a library is missing.
GL_LIBS := libOSMesa.so:libosmesa6 libEGL.so.1:libegl1 libEGL_mesa.so.0:libegl-mesa0
sysdeps:
	@missing=""; for pair in $(GL_LIBS); do lib=$${pair%%:*}; pkg=$${pair##*:}; \
		ldconfig -p 2>/dev/null | grep -q "$$lib" || missing="$$missing $$pkg"; done; \
	if [ -n "$$missing" ]; then echo "installing$$missing (headless OpenGL)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
		apt-get install -y -qq --no-install-recommends $$missing; fi

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis .ruff_cache
