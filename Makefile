# Two entry points (see README): `make demo` (main job) and `make test` (test suite).
# Each creates .venv when missing and installs the project with pinned, CPU-only torch.
PY      ?= python3
VENV    ?= .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
APT_PKGS := libegl1 libegl-mesa0 libgl1-mesa-dri
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test test-all test-fast lint bench docs clean sysdeps

sysdeps:
	@missing=""; for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml setup.py constraints.txt | sysdeps
	@[ -x $(VPY) ] || $(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	# torch first and pinned: the CPU build of 2.13.0 on local disk (never a CUDA download)
	$(VPY) -m pip install -q torch==2.13.0
	# the exact versions CI tests (constraints.txt) of the compatible ranges in pyproject.toml
	$(VPY) -m pip install -q -c constraints.txt -e '.[test,ray,fred]'
	@touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/simbench robustness --speeds 1 2 3 4

# the README's test command: every test but those marked slow (.ci/run runs those too, via test-all)
test: $(STAMP)
	$(VPY) -m pytest -q -m "not slow" tests

test-all: $(STAMP)
	$(VPY) -m pytest -q tests

test-fast: $(STAMP)
	$(VPY) -m pytest -q -x -m "not slow" tests

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(VPY) $$b || exit 1; done

# the documentation site (mkdocs.yml) into build/site; the docs extra is installed into .venv on first use
DOCS_STAMP := $(VENV)/.docs-installed
$(DOCS_STAMP): $(STAMP)
	$(VPY) -m pip install -q -c constraints.txt -e '.[docs]'
	@touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(VENV)/bin/mkdocs build --strict

clean:
	rm -rf $(VENV) build *.egg-info
