# Two commands do all the set-up on a fresh machine:
#   make run    create .venv, install, open the application on its built-in demo
#   make test   create .venv, install, run the whole test suite (GUI tests under Xvfb)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint system-deps headless-demo bench clean wheel-smoke

system-deps:
	bash .ci/system-deps.sh

$(STAMP): pyproject.toml
	$(MAKE) system-deps
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[gui,test]"
	$(BIN)/appedit-viz -q warm-up
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/appedit-viz

headless-demo: $(STAMP)
	$(BIN)/appedit-viz headless-demo

lint: $(STAMP)
	$(BIN)/ruff check appedit_viz plugins tests benchmarks
	$(BIN)/lint-imports

test: $(STAMP) lint
	$(BIN)/python -m pytest -q -ra

wheel-smoke:  # the built wheel in a fresh venv outside the checkout (CI runs it after test)
	bash .ci/wheel-smoke.sh

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
