# Every target installs what it needs into its own virtual environment (.venv).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out
FORCE  ?=

.PHONY: all install generate design figures sweep test bench clean

all: generate design figures

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

install: $(STAMP)

generate: $(STAMP)
	$(VENV)/bin/prosthesis-sym generate $(if $(FORCE),--force,)

design: $(STAMP) generate
	@mkdir -p $(OUT)/design
	$(PY) scripts/design_pi.py --plot $(OUT)/design --json $(OUT)/design/design.json

figures: $(STAMP) generate
	@mkdir -p $(OUT)
	$(VENV)/bin/prosthesis-sym show leg > $(OUT)/leg_equations.txt
	$(VENV)/bin/prosthesis-sym linearize --json > $(OUT)/linear.json
	$(VENV)/bin/prosthesis-sym simulate leg --plot $(OUT)/leg
	$(VENV)/bin/prosthesis-sym damper --plot $(OUT)/damper
	$(VENV)/bin/prosthesis-sym simulate gait --controller all --plot $(OUT)/gait

sweep: $(STAMP) generate
	$(VENV)/bin/prosthesis-sym sweep --subjects 1000 --out $(OUT)/sweep

test: $(STAMP)
	$(PY) -m pytest -q

BENCH_STAMP := $(VENV)/.installed-bench
$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	touch $@

bench: $(BENCH_STAMP) generate
	$(PY) benchmarks/run.py

clean:
	rm -rf $(VENV) build $(OUT) .pytest_cache .hypothesis *.egg-info
