# Two commands for a newcomer: `make demo` and `make test`. Each creates .venv when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: demo test test-fast lint bench clean web

# The browser client (web/: three.js from npm, bundled by esbuild) is built into the package, so
# the wheel carries it. Without npm the Python side works as before: `/` serves a small page that
# only counts packets, and the browser tests skip with a reason.
WEB_BUILT := src/retarget/net/web_page/index.html
WEB_STAMP := web/node_modules/.installed
WEB_SOURCES := $(wildcard web/src/*) web/build.mjs src/retarget/fba/data/baps.csv src/retarget/fba/data/faps.csv
NPM := $(shell command -v npm 2>/dev/null)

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

demo: $(STAMP) web
	$(BIN)/retarget demo --out out/demo

# The suite in parallel workers (pytest-xdist, one per core: TEST_WORKERS=1 for one process), then
# the few real-time checks (the `timing` marker) alone, so that the other workers do not load them.
# Either pytest run exits 5 when it collected no test: make fails then too.
TEST_WORKERS ?= auto
test: $(STAMP) web
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup -m "not timing"
	$(BIN)/python -m pytest -q -m timing

# The developer's quick loop: everything but the long sweeps (the `slow` marker) and the real-time
# checks; make test and CI run those too.
test-fast: $(STAMP) web
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup -m "not slow and not timing"

ifdef NPM
web: $(WEB_BUILT)

# A registry that cannot be reached leaves the client unbuilt (a warning); a build error fails.
$(WEB_STAMP): web/package.json web/package-lock.json
	@cd web && npm ci --no-audit --no-fund --loglevel=error && touch node_modules/.installed \
	  || echo "warning: npm ci failed in web/: the browser client is not built; the browser tests skip"

$(WEB_BUILT): $(WEB_STAMP) $(WEB_SOURCES)
	@if [ -f $(WEB_STAMP) ]; then cd web && npm run --silent build; fi
else
web:
	@echo "npm not found: the browser client (web/) is not built; / serves the packet-counting page" \
	  "and the browser tests skip. Install Node.js >= 20 with npm and run 'make web'."
endif

lint: $(STAMP)
	$(BIN)/ruff check src tracking tests scripts
	$(BIN)/ruff format --check src tracking tests scripts

bench: $(STAMP)
	$(BIN)/python scripts/bench_ik.py

clean:
	rm -rf $(VENV) out build dist .pytest_cache web/node_modules src/retarget/net/web_page
