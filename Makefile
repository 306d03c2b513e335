# Every target installs what it needs into its own virtual environment (.venv).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out
FORCE  ?=

.PHONY: all install generate design figures test clean

all: generate design figures

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

install: $(STAMP)

generate: $(STAMP)
	@echo "generate: not yet implemented (issue 4)"

design: $(STAMP)
	@echo "design: not yet implemented (issue 5)"

figures: $(STAMP)
	@mkdir -p $(OUT)
	$(VENV)/bin/prosthesis-sym show leg > $(OUT)/leg_equations.txt
	$(VENV)/bin/prosthesis-sym linearize --json > $(OUT)/linear.json

test: $(STAMP)
	$(PY) -m pytest -q

clean:
	rm -rf $(VENV) build $(OUT) .pytest_cache .hypothesis *.egg-info
