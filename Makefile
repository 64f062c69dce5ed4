# The README's two commands: `make demo` and `make test`.
# `make demo FRAME=quad-x` flies a quad-X without ESC telemetry (models/quad-x-pwm.onnx).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test demo setup lint typecheck pytest bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e '.[train,dev,fleet]'
	touch $(STAMP)

setup: $(STAMP)

lint: setup
	$(BIN)/ruff format --check monitor sitl training tests benchmarks
	$(BIN)/ruff check monitor sitl training tests benchmarks

typecheck: setup
	$(BIN)/mypy monitor

# Test modules run on JOBS worker processes, each module whole on one worker (its fixtures once).
JOBS ?= 2

pytest: setup
	$(BIN)/pytest -q -n $(JOBS) --dist loadfile

test: lint typecheck pytest

demo: setup
	FRAME=$(or $(FRAME),hexa-x) PATH=$(abspath $(BIN)):$$PATH bash scripts/demo

bench: setup
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf build *.egg-info .pytest_cache .mypy_cache .ruff_cache
