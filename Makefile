# Two commands for a newcomer: `make demo` and `make test`. Each creates .venv when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# opencv-contrib-python-headless replaced opencv-python-headless (it carries the face detector's
# cascades); both install the cv2 package, so an older venv drops the plain wheel (and the contrib
# one, which it may have overwritten) before the install puts contrib back alone.
$(STAMP): pyproject.toml | $(BIN)/python
	if $(BIN)/python -m pip show -q opencv-python-headless >/dev/null 2>&1; then \
	  $(BIN)/python -m pip uninstall --quiet -y opencv-python-headless opencv-contrib-python-headless; fi
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/retarget demo --out out/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src tracking tests scripts
	$(BIN)/ruff format --check src tracking tests scripts

bench: $(STAMP)
	$(BIN)/python scripts/bench_ik.py

clean:
	rm -rf $(VENV) out build dist .pytest_cache
