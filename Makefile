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
	$(BIN)/fapcodec fetch-models
	touch $(STAMP)

.PHONY: help setup demo test test-fast bench bench-real bench-retexture docs-figures lint format bitstreams model
help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-10s %s\n", $$1, $$2}'

setup: $(STAMP) ## create .venv and install fapcodec with its dev tools

demo: $(STAMP) ## synthesise the talking head, encode it (a few minutes), decode it, show the rate
	@mkdir -p $(OUT)
	$(BIN)/fapcodec synth --script talking -o $(OUT)/talking.y4m --truth $(OUT)/talking.csv
	$(BIN)/fapcodec encode $(OUT)/talking.y4m -o $(OUT)/talking.fapc --faps $(OUT)/estimated.csv
	$(BIN)/fapcodec decode $(OUT)/talking.fapc -o $(OUT)/decoded.mp4 --faps $(OUT)/decoded.csv
	$(BIN)/fapcodec info $(OUT)/talking.fapc
	@echo "demo: input $(OUT)/talking.y4m (parameters $(OUT)/talking.csv), stream $(OUT)/talking.fapc,"
	@echo "      decoded video $(OUT)/decoded.mp4 (parameters $(OUT)/decoded.csv; estimates $(OUT)/estimated.csv)"

test: $(STAMP) ## run every test (the product's and the benchmarks')
	$(BIN)/python -m pytest -q

test-fast: $(STAMP) ## the tests not marked slow (a couple of minutes)
	$(BIN)/python -m pytest -q -m "not slow"

bench: $(STAMP) ## benchmark tables, fapcodec next to x264/x265/AV1; CLIP=video [CLIP_FRAMES=100] adds a clip
	$(BIN)/python -m benchmarks.run $(if $(CLIP),--clip '$(CLIP)') $(if $(CLIP_FRAMES),--clip-frames $(CLIP_FRAMES))
	$(BIN)/python -m benchmarks.docs_figures

docs-figures: $(STAMP) ## rewrite the figure tables of README.md and docs/*.md from benchmarks/results/*.json
	$(BIN)/python -m benchmarks.docs_figures

bench-real: $(STAMP) ## every clip of ../shared/clips (or CLIPS=dir; FACE_POINTS=mesh; STREAMS=dir keeps the streams): fapcodec, the floor, x265, AV1 on one yardstick
	$(BIN)/python -m benchmarks.real_video $(if $(CLIPS),--clips '$(CLIPS)') $(if $(FACE_POINTS),--face-points $(FACE_POINTS)) $(if $(STREAMS),--streams '$(STREAMS)')

bench-retexture: $(STAMP) ## the bound of new pictures of the person, on the streams bench-real kept (STREAMS=dir, required)
	$(BIN)/python -m benchmarks.retexture '$(STREAMS)' $(if $(CLIPS),--clips '$(CLIPS)')

lint: $(STAMP) ## ruff check and format check
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP) ## apply ruff's formatting and fixes
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bitstreams: $(STAMP) ## rewrite the conformance streams in bitstreams/ (needs GL)
	$(BIN)/python bitstreams/regenerate.py

model: $(STAMP) ## rebuild models/generic from models/build_generic_head.py
	$(BIN)/python models/build_generic_head.py models/generic
