# Two entry points for a fresh machine: `make demo` (the main job) and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test install clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[record,dev]'
	touch $@

install: $(VENV)/.installed

demo: install
	$(VENV)/bin/miccheck demo

test: install
	$(PY) -m pytest -q

clean:
	rm -rf $(VENV) runs
