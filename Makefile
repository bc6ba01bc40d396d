# The two commands of the README: `make run` (the app) and `make test` (the suite).
# Each creates .venv/ on first use and installs the pinned dependencies into it.
PY ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed

export SDL_AUDIODRIVER ?= dummy
export PYTHONHASHSEED := 0

.PHONY: run test install clean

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

clean:
	rm -rf $(VENV) .cache
