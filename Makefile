# fapcodec: `make demo` and `make test` are all a fresh machine needs.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= demo-output

.DEFAULT_GOAL := help

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

.PHONY: help setup demo test bench lint format model
help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-8s %s\n", $$1, $$2}'

setup: $(STAMP) ## create .venv and install fapcodec with its dev tools

demo: $(STAMP) ## render the built-in synthetic talking head to mp4
	@mkdir -p $(OUT)
	$(BIN)/fapcodec synth --script talking -o $(OUT)/talking.mp4 --truth $(OUT)/talking.csv
	@echo "demo: video in $(OUT)/talking.mp4, its parameters in $(OUT)/talking.csv"

test: $(STAMP) ## run the test suite
	$(BIN)/python -m pytest -q

bench: $(STAMP) ## print the benchmark table
	$(BIN)/python -m benchmarks.run

lint: $(STAMP) ## ruff check and format check
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP) ## apply ruff's formatting and fixes
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

model: $(STAMP) ## rebuild models/generic from models/build_generic_head.py
	$(BIN)/python models/build_generic_head.py models/generic
