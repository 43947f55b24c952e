# Two entry points that do all the set-up on a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
DATA ?= ../shared/data
OUT ?= out

.PHONY: demo test lint bench clean

$(BIN)/.installed: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch is pinned: a plain `torch` would pull a multi-GB CUDA build.
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e ".[test,models]"
	touch $@

demo: $(BIN)/.installed
	$(BIN)/python tools/demo.py --data $(DATA) --out $(OUT)

test: $(BIN)/.installed
	$(BIN)/ruff check svgshade tests tools
	$(BIN)/python -m pytest -q -ra tests

bench: $(BIN)/.installed
	$(BIN)/python tools/bench_render.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache
