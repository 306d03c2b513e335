# Every target installs what it needs into its own virtual environment (.venv).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out
FORCE  ?=

.PHONY: all install tools generate design figures sweep test bench clean

# The embedded tests build the knee controller for Cortex-M and run it in QEMU, and check it with cppcheck's
# MISRA addon: `make test` installs those Debian packages when a tool is missing (root, or sudo).
EMBEDDED_TOOLS    := arm-none-eabi-gcc qemu-system-arm cppcheck
EMBEDDED_PACKAGES := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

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

tools:
	@missing=""; for t in $(EMBEDDED_TOOLS); do command -v $$t >/dev/null 2>&1 || missing="$$missing $$t"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing the embedded toolchain (missing:$$missing)"; \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(EMBEDDED_PACKAGES); \
	fi

test: $(STAMP) tools
	$(PY) -m pytest -q

BENCH_STAMP := $(VENV)/.installed-bench
$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	touch $@

bench: $(BENCH_STAMP) generate
	$(PY) benchmarks/run.py

clean:
	rm -rf $(VENV) build $(OUT) .pytest_cache .hypothesis *.egg-info
