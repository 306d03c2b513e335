# Every target installs what it needs into its own virtual environment (.venv).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out
FORCE  ?=

# The toolkit's matrices are small (the pendulum fit's sparse KKT systems, the knee loop's few states): a second
# BLAS or OpenMP thread only spins beside the work, and the suite's workers are processes. One each, unless set.
export OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: all install tools generate design patient figures sweep docs docs-figures test fuzz bench clean .FORCE
# A recipe that fails leaves no target behind that would look up to date.
.DELETE_ON_ERROR:

# The embedded tests build the knee controller for Cortex-M and run it in QEMU, and check it with cppcheck's
# MISRA addon: `make test` installs those Debian packages when a tool is missing (root, or sudo).
EMBEDDED_TOOLS    := arm-none-eabi-gcc qemu-system-arm cppcheck
EMBEDDED_PACKAGES := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

# `make` writes generated/, the design report and figures, every figure of the commands and the sweep's
# (what the README's first line promises). Each result is a file target on what it is made from, so a
# second `make` with nothing changed does no work:
# - generate: a stamp, $(GEN_STAMP), on the sources that shape generated/ (the generator's own
#   HASHED_SOURCES); its recipe is cheap when nothing changed (the generator compares the input hash
#   and skips), and the stamp keeps make from even starting Python then. The committed generated/
#   is never touched when it is up to date. FORCE=1 regenerates.
# - design, patient, figures, sweep: files under $(OUT) on the package sources, generated/manifest.json and
#   their scripts; the venv is an order-only prerequisite (reinstalling it does not redo the results).
PKG_SOURCES := $(shell find prosthesis_sym -type f \( -name '*.py' -o -name '*.c' -o -name '*.h' -o -name '*.csv' \) -not -path '*/__pycache__/*')
GEN_SOURCES := $(filter prosthesis_sym/model/% prosthesis_sym/symbolic/% prosthesis_sym/control/% prosthesis_sym/codegen/% \
                 prosthesis_sym/linear.py prosthesis_sym/templates.py prosthesis_sym/version.py,$(PKG_SOURCES))
GEN_STAMP   := $(VENV)/.generated
MANIFEST    := generated/manifest.json
DESIGN      := $(OUT)/design/design.json
PATIENT     := $(OUT)/patient/design.json
FIGURES     := $(OUT)/.figures
SWEEP       := $(OUT)/sweep/summary.json
DOCS        := docs/_build/html/index.html

all: generate design patient figures sweep

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

install: $(STAMP)

generate: $(GEN_STAMP)
# pyproject.toml: the pinned sympy and casadi are part of the input hash.
$(GEN_STAMP): $(GEN_SOURCES) pyproject.toml $(if $(FORCE),.FORCE,) | $(STAMP)
	$(VENV)/bin/prosthesis-sym generate $(if $(FORCE),--force,)
	touch $@

design: $(DESIGN)
$(DESIGN): $(PKG_SOURCES) $(MANIFEST) scripts/design_pi.py scripts/paper_claims.toml | $(STAMP) $(GEN_STAMP)
	@mkdir -p $(OUT)/design
	$(PY) scripts/design_pi.py --plot $(OUT)/design --json $@

# One patient's controller (prosthesis-sym design): the per-patient figures, for a short, light subject.
patient: $(PATIENT)
$(PATIENT): $(PKG_SOURCES) $(MANIFEST) | $(STAMP) $(GEN_STAMP)
	@mkdir -p $(OUT)/patient
	$(VENV)/bin/prosthesis-sym design --height 1.6 --mass 55 --plot $(OUT)/patient --json $@

figures: $(FIGURES)
$(FIGURES): $(PKG_SOURCES) $(MANIFEST) | $(STAMP) $(GEN_STAMP)
	@mkdir -p $(OUT)
	$(VENV)/bin/prosthesis-sym show leg > $(OUT)/leg_equations.txt
	$(VENV)/bin/prosthesis-sym linearize --json $(OUT)/linear.json
	$(VENV)/bin/prosthesis-sym simulate leg --plot $(OUT)/leg
	$(VENV)/bin/prosthesis-sym damper --plot $(OUT)/damper
	$(VENV)/bin/prosthesis-sym simulate gait --controller all --plot $(OUT)/gait
	$(VENV)/bin/prosthesis-sym simulate walk --controller all --targets --plot $(OUT)/walk > $(OUT)/walk.txt
	$(VENV)/bin/prosthesis-sym simulate walk --knee rotary --controller all --targets --plot $(OUT)/walk_rotary > $(OUT)/walk_rotary.txt
	$(VENV)/bin/prosthesis-sym simulate walk --knee rotary --faults > $(OUT)/walk_faults.txt
	$(VENV)/bin/prosthesis-sym size-knee --plot $(OUT)/sizing > $(OUT)/sizing.txt
	@mkdir -p $(OUT)/identify
	$(VENV)/bin/prosthesis-sym simulate pendulum --csv $(OUT)/identify/pendulum.csv > /dev/null
	$(VENV)/bin/prosthesis-sym identify $(OUT)/identify/pendulum.csv --out $(OUT)/identify/pendulum_fit.toml --plot $(OUT)/identify > $(OUT)/identify/pendulum_fit.txt
	$(VENV)/bin/prosthesis-sym design --height 1.77 --mass 80 --identified $(OUT)/identify/pendulum_fit.toml --plot $(OUT)/identify/design > $(OUT)/identify/design.txt
	$(VENV)/bin/prosthesis-sym simulate bench --csv $(OUT)/identify/bench.csv > /dev/null
	$(VENV)/bin/prosthesis-sym identify $(OUT)/identify/bench.csv --out $(OUT)/identify/bench_fit.toml --plot $(OUT)/identify > $(OUT)/identify/bench_fit.txt
	touch $@

sweep: $(SWEEP)
$(SWEEP): $(PKG_SOURCES) $(MANIFEST) | $(STAMP) $(GEN_STAMP)
	$(VENV)/bin/prosthesis-sym sweep --subjects 1000 --out $(OUT)/sweep

# The documentation (user guide, command reference, notebook executed, API reference); tests/project/test_docs.py runs
# the same build (warnings are errors) in `make test`. The pages show committed copies of the figures (a clean
# clone builds without drawing them): `make docs-figures` redraws what is stale and copies it (docs/figures.py).
docs: $(DOCS)
$(DOCS): $(PKG_SOURCES) $(wildcard docs/*.py docs/*.rst docs/*.md docs/*.ipynb docs/_ext/*.py docs/_templates/*/*) \
         $(shell find docs/_static -type f) examples/patient_design.ipynb scripts/design_pi.py README.md | $(STAMP)
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html

docs-figures: design patient figures sweep
	$(PY) docs/figures.py $(OUT)

tools:
	@missing=""; for t in $(EMBEDDED_TOOLS); do command -v $$t >/dev/null 2>&1 || missing="$$missing $$t"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing the embedded toolchain (missing:$$missing)"; \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(EMBEDDED_PACKAGES); \
	fi

# The suite on every core up to 4 (pytest-xdist; a module runs whole on one worker, see tests/conftest.py);
# PYTEST_WORKERS= (empty) runs it in one process.
PYTEST_WORKERS ?= -n auto --maxprocesses 4 --dist loadgroup
# Lint, format and types first (seconds): a finding fails the run before the long tests start.
test: $(STAMP) tools
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m mypy prosthesis_sym
	$(PY) -m pytest -q $(PYTEST_WORKERS) --durations=25

# The property tests (Hypothesis) with random seeds and ten times the examples of `make test` (whose examples
# are the same every run: tests/conftest.py). A failure prints its example: add it to the test (@example, or
# FOUND in tests/trust/test_property.py), and `make test` checks it from then on. FUZZ_TESTS narrows the run.
FUZZ_TESTS ?= tests/trust/test_property.py tests/codegen/test_codegen.py
fuzz: $(STAMP)
	PROSTHESIS_SYM_HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -q $(PYTEST_WORKERS) $(FUZZ_TESTS)

BENCH_STAMP := $(VENV)/.installed-bench
$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	touch $@

bench: $(BENCH_STAMP) generate
	$(PY) benchmarks/run.py
	$(PY) -m benchmarks.readme_section

clean:
	rm -rf $(VENV) build $(OUT) .pytest_cache .mypy_cache .hypothesis *.egg-info docs/_build docs/_autosummary docs/jupyter_execute
