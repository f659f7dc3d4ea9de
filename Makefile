# Two commands do everything on a fresh Linux machine with Python 3.11 or 3.12:
#   make demo   plan the default walk (ADMM), walk it in MuJoCo, write figures and a video;
#               installs the package's own dependencies only
#   make test   run the test suite (SKIP_SLOW=1 skips the long integration tests); installs
#               the dev (pytest), cluster (Ray, for the Ray backend's test) and video (moviepy,
#               for gymnasium's RecordVideo) extras on top
# `make` alone sets up .venv with the package's dependencies. Another interpreter:
# make PYTHON=python3.12 demo.
PYTHON ?= python3
# requires-python in pyproject.toml (">=3.11,<3.13"); tests/test_packaging.py checks they agree
PYTHON_VERSIONS := 3.11 3.12
VENV := .venv
BIN := $(VENV)/bin
SYSTEM_STAMP := $(VENV)/.system-packages
# What is installed: the base dependencies (demo), then the extras (test) on top. Each stamp is
# touched after its pip install succeeds, so an interrupted install is redone by the next make.
DEMO_STAMP := $(VENV)/.installed-demo
TEST_STAMP := $(VENV)/.installed-test
TEST_EXTRAS := dev,cluster,video
PIP_INSTALL := $(BIN)/python -m pip install -q -c constraints.txt
OUT ?= out/demo
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: install demo test clean mutate check-python

install: $(DEMO_STAMP)

# The interpreter .venv is (or will be) made from, checked before anything is installed: an
# existing .venv's own python, otherwise $(PYTHON).
empty :=
space := $(empty) $(empty)
NEEDED := Python $(subst $(space), or ,$(strip $(PYTHON_VERSIONS))) (requires-python >=3.11,<3.13)
check-python:
	@if [ -L $(BIN)/python ] || [ -e $(BIN)/python ]; then py=$(BIN)/python; else py="$(PYTHON)"; fi; \
	version=$$("$$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null); \
	case " $(PYTHON_VERSIONS) " in *" $$version "*) exit 0;; esac; \
	if [ "$$py" = $(BIN)/python ]; then \
		if [ -n "$$version" ]; then what="$(VENV) has Python $$version"; \
		else what="$(BIN)/python does not run"; fi; \
		fix="make clean, then make PYTHON=python3.11"; \
	else \
		if [ -n "$$version" ]; then what="PYTHON=$(PYTHON) is Python $$version"; \
		else what="PYTHON=$(PYTHON) is not a working Python interpreter"; fi; \
		fix="pass another, e.g. make PYTHON=python3.11"; \
	fi; \
	echo "make: $$what; this project needs $(NEEDED): $$fix" >&2; \
	exit 1

# Debian packages: OSMesa for headless MuJoCo rendering; then the virtual environment.
$(SYSTEM_STAMP): | check-python
	@if ! dpkg -s libosmesa6 >/dev/null 2>&1; then \
		echo "installing Debian package libosmesa6 (headless rendering)"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq libosmesa6 >/dev/null; \
	fi
	@$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	@touch $@

$(DEMO_STAMP): $(SYSTEM_STAMP) pyproject.toml constraints.txt
	$(PIP_INSTALL) -e .
	@touch $@

$(TEST_STAMP): $(DEMO_STAMP) pyproject.toml constraints.txt
	$(PIP_INSTALL) -e ".[$(TEST_EXTRAS)]"
	@touch $@

demo: $(DEMO_STAMP)
	$(BIN)/python scripts/demo.py --out $(OUT)

test: $(TEST_STAMP)
	$(BIN)/python -m pytest -q $(if $(SKIP_SLOW),--skip-slow,)

clean:
	rm -rf $(VENV) out .pytest_cache

# Mutation testing of the contract modules with their fast tests (mutmut; not in CI, not in
# `make test`; hours on two cores): MODULES="reference_checks audit" picks some (default: all
# of scripts/mutate.py's MODULES), results in out/mutate/ and README "Mutation testing".
MODULES ?=
mutate: $(TEST_STAMP)
	@$(BIN)/python -c "import mutmut" 2>/dev/null || $(PIP_INSTALL) -e ".[mutate]"
	$(BIN)/python scripts/mutate.py $(MODULES)
