# Two entry points: `make parkour` (the main job) and `make test`. All create .venv when missing.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: parkour demo test test-slow bench

# constraints.txt pins every package to the versions the shipped skill library was checked
# with (frozen on Python 3.11). Refresh it after changing a dependency, from a .venv that
# passes make test and make test-slow (torch's local tag +cpu dropped, as in the pin below):
#   .venv/bin/pip freeze --exclude-editable | sed 's/+cpu$//' > constraints.txt
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	# torch first and pinned: the CPU build on local disk; an unpinned request pulls CUDA.
	$(VENV)/bin/pip install -q torch==2.13.0
	$(VENV)/bin/pip install -q -c constraints.txt -e '.[dev]'
	touch $@

parkour: $(STAMP)
	$(VENV)/bin/rsg parkour --out out/parkour

demo: $(STAMP)
	$(VENV)/bin/rsg demo --out out/demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(VENV)/bin/python -m pytest -q

test-slow: $(STAMP)
	$(VENV)/bin/python -m pytest -q -m slow

bench: $(STAMP)
	$(VENV)/bin/python -m sim.bench
