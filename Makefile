# The commands of the README: `make run` (the app), `make test` (the suite) and `make lint` (ruff and mypy).
# Each creates .venv/ on first use and installs the pinned dependencies into it.
PY ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed

export SDL_AUDIODRIVER ?= dummy
export PYTHONHASHSEED := 0

.PHONY: run test lint install clean

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PY) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/python main.py $(ARGS)

test: $(STAMP)
	SDL_VIDEODRIVER=offscreen $(VENV)/bin/python -m pytest -q $(PYTEST_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) .cache
