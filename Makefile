# toonlit: `make run` serves on $(PORT); `make test` runs lint, types and the suite.
PORT ?= 8000
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
SRC := renderer schemas service

.PHONY: setup system test lint run openapi goldens clean

$(STAMP): pyproject.toml scripts/setup-system.sh
	@bash scripts/setup-system.sh
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "toonlit needs Python 3.11 or newer"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $(STAMP)

setup: $(STAMP)

system:
	@bash scripts/setup-system.sh

lint: setup
	$(BIN)/ruff check $(SRC) tests
	$(BIN)/ruff format --check $(SRC) tests
	$(BIN)/mypy $(SRC)

# the browser tests drive Debian's Chromium; `make test` installs it (root) or names it
test: setup lint
	@TOONLIT_OPTIONAL_PACKAGES="chromium fonts-dejavu-core" bash scripts/setup-system.sh
	$(BIN)/python -m pytest

openapi: setup
	$(BIN)/python -m service.openapi

goldens: setup
	$(BIN)/python -m tests.golden

glsl-snapshots: setup
	$(BIN)/python -m tests.glsl_snapshots

run: system setup
	$(BIN)/toonlit serve --host 0.0.0.0 --port $(PORT)

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
