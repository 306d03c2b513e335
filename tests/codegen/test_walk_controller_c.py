"""The generated walking controller in C on the host: strict builds in both precisions and under
many flags, refused under the flags that assume no NaN, no heap, no globals, no library, every name prefixed, and
bit for bit equal to the Python controller (float32 and double) over a whole recorded walk and over fault
sequences, its fail-safe included.

The replays go through the link driver (``embedded/templates/walk_link.c``, the same source the emulated
targets run) built with AddressSanitizer and UBSan; :class:`~prosthesis_sym.embedded.walk_link.WalkMirror`
is the Python controller driven by the same records.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from prosthesis_sym.codegen.walk_controller_c import (
    WALK_CODE_NAMES,
    WALK_CONFIG_FIELDS,
    default_walk_config,
    walk_printer,
)
from prosthesis_sym.control.program import Require, python_source
from prosthesis_sym.control.walk import (
    CONFIG_FIELDS,
    STATES,
    WALK_CONFIG_ERRORS,
    walk_controller_config,
    walk_step_program,
)
from prosthesis_sym.embedded import walk_link as wl
from prosthesis_sym.embedded.toolchain import STRICT
from prosthesis_sym.embedded.walk_measure import recorded_walk
from prosthesis_sym.parameters import walking_subject
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.runtime.functions import generated_dir

pytestmark = pytest.mark.compiler
needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
SOURCE = generated_dir() / "c" / "walk_controller.c"
HEADER = generated_dir() / "c" / "walk_controller.h"
SANITIZE = ("-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g")
PRECISIONS = tuple(wl.PRECISIONS)


@pytest.fixture(scope="module")
def config():
    subject = walking_subject()
    return walk_controller_config(subject.damper, subject.walk.body_mass, subject.leg.g)


@pytest.fixture(scope="module")
def drivers(tmp_path_factory):
    """The link driver with the generated controller, sanitized, per precision."""
    folder = tmp_path_factory.mktemp("walk_link")
    return {p: wl.build_host_link(p, folder, flags=SANITIZE) for p in PRECISIONS}


@needs_cc
@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize(
    "flags",
    [
        ["-O0"],
        ["-O1"],
        ["-O2"],
        ["-O3"],
        ["-Os"],
        ["-O2", "-Wconversion", "-Wshadow"],
        ["-O2", "-funsafe-math-optimizations", "-fno-math-errno"],
    ],
    ids=lambda f: " ".join(f),
)
def test_walk_controller_compiles_warning_free(tmp_path, precision, flags):
    proc = subprocess.run(
        [find_compiler(), *STRICT, *wl.PRECISIONS[precision], *flags, "-c", str(SOURCE), "-o", str(tmp_path / "w.o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


@needs_cc
@pytest.mark.parametrize("flags", [["-ffast-math"], ["-ffinite-math-only"], ["-Ofast"]], ids=lambda f: f[0])
def test_walk_controller_refuses_flags_that_assume_no_nan(tmp_path, flags):
    proc = subprocess.run(
        [find_compiler(), *STRICT, *flags, "-c", str(SOURCE), "-o", str(tmp_path / "w.o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode != 0 and "must not be compiled with -ffast-math" in proc.stderr


def test_walk_controller_uses_no_heap_no_globals_and_no_library():
    body = SOURCE.read_text().split("*/", 1)[1]
    includes = [line for line in body.splitlines() if line.startswith("#include")]
    assert includes == ['#include "walk_controller.h"', "#include <stddef.h>", "#include <stdint.h>"]
    for banned in (
        "malloc",
        "calloc",
        "free(",
        "printf",
        "math.h",
        "fabs",
        " isfinite(",
        "static double",
        "static float",
    ):
        assert banned not in body, banned
    top_level = [line for line in body.splitlines() if line and not line[0].isspace() and line.endswith(";")]
    assert top_level == [], top_level  # no file-scope variables
    head = HEADER.read_text()
    for promised in (
        "Ts = 0.001 s",
        "What the caller must do",
        "Return codes",
        "Example",
        "[rad/s]",
        "[N]",
        *WALK_CONFIG_ERRORS.values(),
        *STATES,
    ):
        assert promised in head, promised


@needs_cc
def test_every_exported_symbol_and_public_name_of_the_walk_controller_is_prefixed(tmp_path):
    obj = tmp_path / "w.o"
    subprocess.run([find_compiler(), *STRICT, "-c", str(SOURCE), "-o", str(obj)], check=True)
    nm = subprocess.run(
        [shutil.which("nm") or "nm", "-g", "--defined-only", str(obj)], capture_output=True, text=True, check=True
    ).stdout.split()
    exported = nm[2::3]
    assert exported and all(name.startswith("psym_walk_") for name in exported), exported
    code = re.sub(r"/\*.*?\*/", "", HEADER.read_text(), flags=re.S)
    macros = re.findall(r"^#define (\w+)", code, flags=re.M)
    types = re.findall(r"}\s*(\w+);|typedef \w+ (\w+);", code)
    assert macros and all(m.startswith("PSYM_WALK_") for m in macros), macros
    assert all(t.startswith("psym_walk_") for pair in types for t in pair if t), types
    struct = re.search(r"typedef struct \{\n(.*?)\} psym_walk_config;", code, flags=re.S).group(1)
    assert re.findall(r"psym_walk_real (\w+);", struct) == list(CONFIG_FIELDS)


def test_the_python_and_c_steps_are_both_printed_from_the_one_program():
    program = walk_step_program()
    requires = sum(isinstance(st, Require) for st in program.statements)
    declarations, body = walk_printer().step_body()
    assert requires == 4 and python_source(program).count("return False") == requires
    assert body.count("return psym_walk_fail_safe(cfg, state, out);") == requires
    text = SOURCE.read_text()
    assert body in text and declarations in text
    assert [name for name, _, _ in WALK_CONFIG_FIELDS] == list(CONFIG_FIELDS)
    assert all(f"#define PSYM_WALK_{name} {code}" in HEADER.read_text() for code, name in WALK_CODE_NAMES.items())


@needs_cc
@pytest.mark.parametrize("precision", PRECISIONS)
def test_c_equals_python_bit_for_bit_over_a_whole_walk_and_the_fault_sequences(drivers, config, precision):
    """The sensed inputs of a 10-stride walk (the Python controller of the precision in the loop), then the fault
    sequences: every reply of the C (voltage, gait state, fault, code, memory) equals the Python's bit for bit,
    and the Python replay is the walk's own voltages."""
    single = precision == "float"
    run = recorded_walk(config, single)
    head, walk = wl.config_rows(config), wl.walk_rows(run)
    rows = head + walk + wl.fault_rows(config)
    got = wl.run_host_batch(drivers[precision], rows, single)
    want = wl.expected_replies(config, rows, single)
    bad = [k for k in range(len(rows)) if got[k].tobytes() != want[k].tobytes()]
    assert bad == [], [(rows[k], got[k], want[k]) for k in bad[:3]]
    walked = want[len(head) : len(head) + len(walk)]
    assert walked["voltage"].astype(float).tobytes() == run.voltage.tobytes()
    assert np.array_equal(walked["state"], run.gait_state)
    # the walk went through every state and the fault sequences through the fail-safe and back
    assert set(walked["state"]) == set(range(len(STATES))) and len(walk) > 10_000
    steps = got[[row[0] == wl.OP_STEP for row in rows]]
    assert steps["fault"].sum() > 500 and (steps["fault"] == 0).sum() > 10_000
    assert np.all(np.isfinite(steps["voltage"]))


@needs_cc
@pytest.mark.parametrize("precision", PRECISIONS)
def test_the_c_refuses_a_safe_voltage_outside_0_vmax_and_then_holds_0_v(drivers, config, precision):
    single = precision == "float"
    safe = CONFIG_FIELDS.index("safe_voltage")
    load = 1.1 * config.body_weight
    for value in (1.01 * config.v_max, -0.01, math.inf, math.nan):
        rows = [
            *wl.config_rows(config),
            (wl.OP_SET_FIELD, safe, (value,)),
            (wl.OP_INIT, 0, ()),
            (wl.OP_STEP, 0, (0.1, 0.0, load)),
            (wl.OP_STEP, 0, (0.1, 0.0, load)),
        ]
        got = wl.run_host_batch(drivers[precision], rows, single)
        assert got[-3]["code"] == 4, value  # PSYM_WALK_E_SAFE_VOLTAGE
        assert WALK_CODE_NAMES[4] == "E_SAFE_VOLTAGE"
        assert np.all(got[-2:]["fault"] == 1) and np.all(got[-2:]["voltage"] == 0.0), value
    # a valid safe voltage is held whatever the inputs, until a re-arm
    rows = [
        *wl.config_rows(config),
        (wl.OP_SET_FIELD, safe, (0.4 * config.v_max,)),
        (wl.OP_INIT, 0, ()),
        (wl.OP_STEP, 0, (math.nan, 0.0, load)),
        (wl.OP_STEP, 0, (0.1, 0.0, load)),
        (wl.OP_INIT, 0, ()),
        (wl.OP_STEP, 0, (0.1, 0.0, load)),
    ]
    got = wl.run_host_batch(drivers[precision], rows, single)
    held = np.float32(0.4 * config.v_max) if single else 0.4 * config.v_max
    assert list(got[-5:]["fault"]) == [0, 1, 1, 0, 0] and np.all(got[-4:-2]["voltage"] == held)
    assert got[-1]["voltage"] == (np.float32(config.v_stance_flexion) if single else config.v_stance_flexion)


@needs_cc
def test_the_generated_default_configuration_is_the_default_walking_subjects(drivers):
    """``psym_walk_default_config`` holds what ``simulate walk`` gives its semi-active knee for the default
    subject (read back field by field from the driver, which starts from it), and the manifest records it."""
    import dataclasses
    import json

    from prosthesis_sym.simulate.walk import default_safe_voltage, knee_controller_config

    subject = walking_subject()
    walk = knee_controller_config(subject)
    assert walk.safe_voltage == default_safe_voltage(subject) == 0.0  # the rule's pick for the paper's damper
    assert default_walk_config() == walk
    rows = [(wl.OP_GET_FIELD, i, ()) for i in range(len(CONFIG_FIELDS))]
    got = wl.run_host_batch(drivers["double"], rows, False)
    assert dict(zip(CONFIG_FIELDS, got["value"].tolist())) == dataclasses.asdict(walk)
    manifest = json.loads((generated_dir() / "manifest.json").read_text())["c_walk_controller"]
    assert manifest["config"] == dataclasses.asdict(walk)
    assert manifest["sources"] == ["c/walk_controller.c", "c/walk_controller.h"]
