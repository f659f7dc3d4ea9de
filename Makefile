# Two commands do everything on a fresh machine with Python 3.11:
#   make demo   plan the default walk (ADMM), walk it in MuJoCo, write figures and a video
#   make test   run the test suite (SKIP_SLOW=1 skips the long integration tests); installs
#               the [cluster] extra (ray) too, for the Ray backend's test
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SYSTEM_STAMP := $(VENV)/.system-packages
OUT ?= out/demo
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: demo test install clean mutate

install: $(STAMP)

# Debian packages: OSMesa for headless MuJoCo rendering.
$(SYSTEM_STAMP):
	@if ! dpkg -s libosmesa6 >/dev/null 2>&1; then \
		echo "installing Debian package libosmesa6 (headless rendering)"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq libosmesa6 >/dev/null; \
	fi
	@$(PYTHON) -m venv $(VENV)
	@touch $@

$(STAMP): $(SYSTEM_STAMP) pyproject.toml constraints.txt
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e ".[dev,cluster]"
	@touch $@

demo: $(STAMP)
	$(BIN)/python scripts/demo.py --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -q $(if $(SKIP_SLOW),--skip-slow,)

clean:
	rm -rf $(VENV) out .pytest_cache

# Mutation testing of the contract modules with their fast tests (mutmut; not in CI, not in
# `make test`; hours on two cores): MODULES="reference_checks audit" picks some (default: all
# of scripts/mutate.py's MODULES), results in out/mutate/ and README "Mutation testing".
MODULES ?=
mutate: $(STAMP)
	@$(BIN)/python -c "import mutmut" 2>/dev/null || $(BIN)/python -m pip install -q -c constraints.txt -e ".[mutate]"
	$(BIN)/python scripts/mutate.py $(MODULES)
