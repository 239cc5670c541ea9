# toonlit: `make run` serves on $(PORT); `make test` runs lint, types and the suite.
PORT ?= 8000
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
SRC := renderer schemas service

.PHONY: setup system test test-explore lint run openapi reference docs guide gpu-kit goldens glsl-snapshots container-smoke lock clean

$(STAMP): pyproject.toml requirements.lock requirements-build.lock requirements-dev.lock scripts/setup.sh scripts/setup-system.sh
	VENV=$(VENV) bash scripts/setup.sh --dev
	@touch $(STAMP)

setup: $(STAMP)

system:
	@bash scripts/setup-system.sh

lint: setup
	$(BIN)/ruff check $(SRC) tests
	$(BIN)/ruff format --check $(SRC) tests
	$(BIN)/mypy $(SRC)

# the browser tests drive Debian's Chromium, the sheet tests its Godot 3 server and the export tests Godot 3 under Xvfb; `make test` installs them (root) or names them
test: setup lint
	@TOONLIT_OPTIONAL_PACKAGES="chromium fonts-dejavu-core godot3-server godot3 xvfb xauth" bash scripts/setup-system.sh
	@$(BIN)/python scripts/fetch_three.py  # three.js for the viewer reference test, once
	@$(BIN)/python scripts/fetch_engines.py  # Phaser and PixiJS for the sheet tests, once
	$(BIN)/python -m pytest

# docs/preview.md's screenshots taken again from the page (the suite compares them): after the
# page changes on purpose
guide: setup
	TOONLIT_UPDATE_GUIDE=1 $(BIN)/python -m pytest tests/test_workbench.py -k guides_screenshots

# the property tests with fresh random examples each run (make test always draws the same)
test-explore: setup
	TOONLIT_EXPLORE=1 $(BIN)/python -m pytest tests/test_properties.py tests/test_gl.py tests/test_service_properties.py

# every package the venv and the image install, pinned with their hashes for Linux x86-64,
# Python 3.11 (the image's): requirements.lock the runtime, requirements-build.lock the installer
# and build backends, requirements-dev.lock the test and lint tools. Each later lock is
# constrained by the earlier ones, so a package has one version in all three (a test checks)
UV_COMPILE = $(BIN)/uv pip compile pyproject.toml --python-version 3.11 \
  --python-platform x86_64-manylinux_2_28 --generate-hashes --no-header
lock: setup
	$(UV_COMPILE) -o requirements.lock
	$(UV_COMPILE) --extra build -c requirements.lock -o requirements-build.lock
	$(UV_COMPILE) --extra test -c requirements.lock -c requirements-build.lock \
	  -o requirements-dev.lock
	$(BIN)/uv pip compile tests/data/gpu-machine.in --python-version 3.12 \
	  --python-platform x86_64-manylinux_2_28 --generate-hashes --no-header \
	  -o tests/data/gpu-machine.lock

openapi: setup
	$(BIN)/python -m service.http.openapi

# docs/reference.md from the scene models, and docs/index.md from the README (tests compare both)
reference: setup
	$(BIN)/python -m schemas.reference
	$(BIN)/python scripts/docs_index.py

# the documentation as a static site in site/, offline (mkdocs.yml), every link checked
docs: reference
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# the wheels a GPU machine without network needs for scripts/gpu-bench.sh (scripts/gpu_kit.py)
gpu-kit: setup
	$(BIN)/python scripts/gpu_kit.py --out gpu-kit

goldens: setup
	$(BIN)/python -m tests.golden

glsl-snapshots: setup
	$(BIN)/python -m tests.glsl_snapshots

run: system setup
	$(BIN)/toonlit serve --host 0.0.0.0 --port $(PORT)

# Proves docker/Dockerfile's recipe without a Docker engine: a debootstrapped Debian root, the
# Dockerfile's install steps in a chroot, then one render through `toonlit serve` there.
container-smoke:
	python3 scripts/container_smoke.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis site gpu-kit .gpu-kit-cache
