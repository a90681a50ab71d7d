# Two commands do all the set-up on a fresh Debian 12 machine (see README):
#   make demo   installs what is missing (Debian's liggghts and yade, a venv, the package) and runs the main job
#   make test   the same installs, then the test suite
# Both are idempotent. Override VENV or PYTHON if you like: make test VENV=/opt/granseg PYTHON=python3.11

VENV    ?= .venv
PYTHON  ?= python3
SUDO    := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
BIN     := $(VENV)/bin
DEMO_OUT ?= granseg-demo

.PHONY: setup engines venv demo demo-quick test test-slow bench clean

engines:
	@if command -v liggghts >/dev/null 2>&1 && command -v yade >/dev/null 2>&1 && ldconfig -p | grep -q libEGL_mesa; then \
	  echo "engines: liggghts, yade and Mesa EGL present"; \
	else \
	  echo "engines: installing Debian's liggghts, yade and Mesa EGL (about 1 GB)"; \
	  $(SUDO) apt-get update -q && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q --no-install-recommends liggghts yade libegl1 libegl-mesa0 libgl1-mesa-dri; \
	fi

$(BIN)/.granseg-installed: pyproject.toml
	@[ -x $(BIN)/python ] || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $@

venv: $(BIN)/.granseg-installed

setup: engines venv

demo: setup
	$(BIN)/granseg demo --out $(DEMO_OUT)

demo-quick: setup
	$(BIN)/granseg demo --quick --out $(DEMO_OUT)-quick

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

bench: setup
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
