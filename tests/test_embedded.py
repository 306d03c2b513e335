"""The generated knee controller on emulated Cortex-M4F and Cortex-M0+ (issue 12, item 4).

Cross-compiled strict (``-std=c99 -Wall -Wextra -Werror -pedantic -Wdouble-promotion``) in float and double,
run in ``qemu-system-arm`` with semihosting on the recorded closed-loop semi-active swing and the fault
sequences: the target prints every result as IEEE bits and must equal the host build of the same driver bit for
bit, and the host must equal the Python controller (float32 for the float build). A 50-step instruction trace
per target and precision gives the executed instructions per step and a cycle estimate, which must fit the
1 ms sample time at the stated clock.

On a machine without the cross tools these tests skip with the reason; with ``CI`` set they fail instead (the
Makefile installs the Debian packages before pytest, so in CI they always run).
"""

from __future__ import annotations

import numpy as np
import pytest

from prosthesis_sym.codegen.controller_c import config_fields
from prosthesis_sym.control.knee import MODE_CODES
from prosthesis_sym.runtime.functions import find_compiler

from . import embedded_support as es
from .knee_c import OP_STEP, PRECISIONS, fault_rows

TRACED_STEPS = 50  # single-step logging is slow: the instruction count runs on the swing's first 50 samples


def require_tools(tools=es.CROSS_TOOLS):
    """Skip (developer machine) or fail (``CI`` set) when a tool is missing."""
    missing = es.missing_tools(tools) + ([] if find_compiler() else ["a host C compiler (cc)"])
    if missing:
        message = (f"missing {', '.join(missing)}: install the Debian packages {es.DEBIAN_PACKAGES} "
                   "(make tools)")
        if es.in_ci():
            pytest.fail(message + " - CI must run the embedded tests", pytrace=False)
        pytest.skip(message)


@pytest.fixture(scope="module")
def config():
    return es.default_config("semi-active")


class Replay:
    """The records of one precision, their header, the host's and the Python mirror's lines."""

    def __init__(self, config, precision, workdir):
        self.precision, self.workdir = precision, workdir
        single = precision == "float"
        self.swing = es.swing_rows(config, single)
        self.rows = self.swing + fault_rows(config)
        real_fields = len(config_fields(config))
        mode = MODE_CODES[config.mode]
        es.write_header(workdir / "replay_data.h", self.rows, mode, real_fields)
        self.subset_dir = workdir / "subset"
        self.subset_dir.mkdir()
        es.write_header(self.subset_dir / "replay_data.h", self.swing[:TRACED_STEPS], mode, real_fields)
        self.mirror = es.mirror_lines(config, self.rows, single, mode)
        self.host = es.run_host(workdir, precision, workdir)
        self.builds = {}

    def build(self, target):
        """The cross-compiled controller and the linked replay ELF of ``target`` (built once)."""
        if target.name not in self.builds:
            build = es.compile_controller(target, self.precision, self.workdir)
            self.builds[target.name] = (build, es.link_replay(build, self.workdir, self.workdir, "replay"))
        return self.builds[target.name]


@pytest.fixture(scope="module")
def replays(config, tmp_path_factory):
    require_tools()
    return {p: Replay(config, p, tmp_path_factory.mktemp(f"embedded_{p}")) for p in PRECISIONS}


@pytest.mark.parametrize("precision", PRECISIONS)
def test_host_replay_equals_the_python_controller(replays, precision):
    replay = replays[precision]
    assert len(replay.host) == len(replay.rows) + 1 and replay.host[-1] == f"end {len(replay.rows)}"
    mismatches = [(a, b) for a, b in zip(replay.host, replay.mirror) if a != b]
    assert replay.host == replay.mirror, mismatches[:3]
    # both paths exercised: the swing drives the damper, the fault sequence latches and re-arms
    swing = [line.split() for line in replay.host[:len(replay.swing)]]
    assert len(swing) > 350 and sum(int(f[5], 16) != 0 for f in swing) > 50 and all(f[2] == "0" for f in swing)
    steps = [line.split() for line, row in zip(replay.host, replay.rows) if row[0] == OP_STEP]
    faults = sum(f[2] == "1" for f in steps)
    assert faults > 40 and len(steps) - faults > 20


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("target", es.TARGETS)
def test_target_equals_host_bit_for_bit(replays, target, precision):
    replay = replays[precision]
    _, elf = replay.build(es.TARGETS[target])
    lines = es.run_qemu(es.TARGETS[target], elf)
    mismatches = [(a, b) for a, b in zip(lines, replay.host) if a != b]
    assert lines == replay.host, (len(lines), mismatches[:3])


def test_a_contracted_build_is_caught(replays, config):
    """The comparison has teeth: the M4F float build with fused multiply-adds (-ffp-contract=fast, what
    -std=gnu99 allows) differs from the host in the last bits, and the bit-for-bit check sees it."""
    replay, target = replays["float"], es.TARGETS["cortex-m4f"]
    workdir = replay.workdir / "contracted"
    build = es.compile_controller(target, "float", workdir, extra=["-ffp-contract=fast"])
    lines = es.run_qemu(target, es.link_replay(build, replay.workdir, workdir, "contracted"))
    assert len(lines) == len(replay.host)
    assert sum(a != b for a, b in zip(lines, replay.host)) > 0


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("target", es.TARGETS)
def test_size_stack_and_instructions_per_step(replays, target, precision):
    replay, core = replays[precision], es.TARGETS[target]
    build, _ = replay.build(core)
    size = es.code_size(build.obj)
    assert size["text"] > 0 and size["data"] == 0 and size["bss"] == 0  # no globals, nothing to initialise
    usage = es.stack_usage(build.stack_usage)
    assert "psym_knee_step" in usage and all(kind == "static" for _, kind in usage.values()), usage  # bounded

    elf = es.link_replay(build, replay.subset_dir, replay.subset_dir, "traced")
    dis = es.disassemble(elf)
    lines, calls = es.run_traced(core, elf, replay.subset_dir, dis)
    assert lines == replay.mirror[:TRACED_STEPS] + [f"end {TRACED_STEPS}"]  # the traced run computed the swing
    assert len(calls) == TRACED_STEPS
    instructions = np.array([len(c) - 1 for c in calls])
    cycles = np.array([es.cycles(c, dis, core.name) for c in calls])
    assert np.all(instructions > 0) and np.all(cycles >= instructions)
    # the replayed stack depth includes the step's own frame (and its callees', libgcc's among them)
    assert max(es.stack_depth(c, dis) for c in calls) >= usage["psym_knee_step"][0]
    budget = core.clock_hz * es.default_config().Ts
    assert cycles.max() < budget, f"{target} {precision}: {cycles.max()} cycles > {budget:.0f} in one sample"
