# Two entry points for a fresh machine; both install into .venv/ at the repository root.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test install

$(BIN)/riskltl: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test,highway]'
	touch $(BIN)/riskltl

install: $(BIN)/riskltl

demo: install
	$(BIN)/riskltl reproduce --out out

test: install
	$(BIN)/python -m pytest
