"""The generated knee controller on emulated Cortex-M: build, run in QEMU, measure (tests and scripts only).

Shared by ``tests/test_embedded.py`` and ``scripts/embedded_report.py``. The target driver
(``tests/c/target/replay.c``) replays records from a generated ``const`` array header and prints every result
as exact IEEE bits; the same source is built for the host, and the Python mirror
(:class:`tests.knee_c.PythonMirror`) predicts the same lines.

Records are the rows of :mod:`tests.knee_c` (``(op, arg, values)``); the header stores each value as the IEEE
bits of ``psym_knee_real`` (float32 rounding for the float build, done here as the C cast would do it), so the
target runs no conversion and the controller sees exactly the recorded inputs.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np

from prosthesis_sym.codegen.controller_c import config_fields
from prosthesis_sym.control.knee import (
    KneeControllerConfig,
    controller_config,
    controller_step,
)
from prosthesis_sym.parameters import load_parameters
from prosthesis_sym.runtime.functions import find_compiler, generated_dir
from prosthesis_sym.runtime.gait import simulate_swing

from .knee_c import (
    OP_FIELD,
    OP_INIT,
    OP_MEMORY,
    OP_MODE,
    OP_STEP,
    PRECISIONS,
    STRICT,
    PythonMirror,
)

TARGET_DIR = Path(__file__).with_name("c") / "target"
CROSS_TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-objdump", "qemu-system-arm")
MISRA_TOOLS = ("cppcheck",)
DEBIAN_PACKAGES = "gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck"
OPT = ["-O2"]
QEMU_TIMEOUT = 120  # [s] a hung target (it should never hang: faults exit through semihosting)


@dataclass(frozen=True)
class Target:
    """One emulated microcontroller.

    Attributes
    ----------
    name : str
    cpu : tuple of str
        ``arm-none-eabi-gcc`` flags of the core and its floating-point ABI.
    machine : str
        ``qemu-system-arm -M`` machine.
    linker_script : str
        File in ``tests/c/target``.
    clock_hz : float [Hz]
        Core clock of the cycle estimate (a typical part of this core).
    """

    name: str
    cpu: tuple[str, ...]
    machine: str
    linker_script: str
    clock_hz: float


TARGETS = {
    "cortex-m4f": Target("cortex-m4f", ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"),
                         "mps2-an386", "m4f.ld", 80e6),
    "cortex-m0plus": Target("cortex-m0plus", ("-mcpu=cortex-m0plus", "-mthumb", "-mfloat-abi=soft"), "microbit",
                            "m0.ld", 48e6),
}


def missing_tools(tools=CROSS_TOOLS) -> list[str]:
    """Which of ``tools`` are not on PATH."""
    return [t for t in tools if shutil.which(t) is None]


def in_ci() -> bool:
    """True where the embedded checks must run (a missing tool is then a failure, never a skip)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def default_config(mode: str = "semi-active") -> KneeControllerConfig:
    params = load_parameters()
    return controller_config(params.leg, params.damper, params.knee, mode)


# --------------------------------------------------------------------------- records

def swing_rows(config: KneeControllerConfig, single: bool) -> list[tuple]:
    """The controller's inputs ``(phi_ref, phi, phidot, tau_ff)`` of each sample of the closed-loop semi-active
    swing, with the Python controller (in ``single`` precision or double) in the loop; one step row each."""
    rows = []

    def recording_step(cfg, state, phi_ref, phi, phidot, tau_ff):
        rows.append((OP_STEP, 0, (float(phi_ref), float(phi), float(phidot), float(tau_ff))))
        return controller_step(cfg, state, phi_ref, phi, phidot, tau_ff, single=single)

    simulate_swing(load_parameters(), "semi-active", 1, config=config, step=recording_step)
    return rows


def fault_rows(config: KneeControllerConfig) -> list[tuple]:
    """Valid and invalid inputs, configurations and states interleaved, with re-arming (the host suite's
    sequence of tests/test_controller_c.py, copied so that both can evolve)."""
    names = [name for name, _, _ in config_fields(config)]
    ok = (0.7, 0.6, -3.0, -4.0)
    rows = [(OP_STEP, 0, ok)]
    for position in range(4):
        for bad in (math.nan, math.inf, -math.inf, 1e308, -1e308):
            inputs = list(ok)
            inputs[position] = bad
            rows += [(OP_STEP, 0, tuple(inputs)), (OP_STEP, 0, ok), (OP_INIT, 0, ()), (OP_STEP, 0, ok)]
    rows += [(OP_STEP, 0, (0.7, 0.6, 29.0, 0.0)), (OP_STEP, 0, (0.7, 0.6, 31.0, 0.0)), (OP_INIT, 0, ()),
             (OP_STEP, 0, (2.9, 0.6, 1.0, 0.0)), (OP_INIT, 0, ()), (OP_STEP, 0, (0.7, -0.7, 1.0, 0.0)),
             (OP_INIT, 0, ()), (OP_STEP, 0, (5e-324, -0.0, -0.0, 5e-324))]
    rows += [(OP_MEMORY, 0, (math.nan,)), (OP_STEP, 0, ok), (OP_INIT, 0, ()), (OP_STEP, 0, ok)]
    defaults = PythonMirror(config).values
    for name in ("Ts", "Kp", "torque_limit", "moment_arm", "v_max", "alpha_b", "phidot_max"):
        i = names.index(name)
        for bad in (math.nan, math.inf, 0.0, -1.0):
            rows += [(OP_FIELD, i, (bad,)), (OP_STEP, 0, ok), (OP_INIT, 0, ()), (OP_STEP, 0, ok),
                     (OP_FIELD, i, (defaults[name],)), (OP_INIT, 0, ()), (OP_STEP, 0, ok)]
    rows += [(OP_MODE, 7, ()), (OP_STEP, 0, ok), (OP_INIT, 0, ()), (OP_MODE, 0, ()), (OP_INIT, 0, ()),
             (OP_STEP, 0, ok), (OP_MODE, 1, ()), (OP_INIT, 0, ()), (OP_STEP, 0, ok)]
    return rows


def _bits(value: float, single: bool) -> str:
    """The IEEE bits of ``value`` as psym_knee_real, in hex (float32 rounding as the C cast does)."""
    with np.errstate(over="ignore"):
        if single:
            return f"{int(np.array(value, np.float32).view(np.uint32)):08x}"
        return f"{int(np.array(value, np.float64).view(np.uint64)):016x}"


def write_header(path: Path, rows, mode: int, real_fields: int) -> Path:
    """The replay records as ``replay_data.h`` (both precisions, chosen by ``PSYM_KNEE_DOUBLE``)."""
    def table(single: bool) -> str:
        suffix = "UL" if single else "ULL"
        lines = []
        for op, arg, v in rows:
            v = tuple(v) + (0.0,) * (4 - len(v))
            lines.append(f"    {{{op}, {arg}, {{{', '.join(f'0x{_bits(x, single)}{suffix}' for x in v)}}}}},")
        return "\n".join(lines)

    text = f"""/* Replay records of the knee controller: generated by tests/embedded_support.py. */
#ifndef REPLAY_DATA_H
#define REPLAY_DATA_H
#include <stdint.h>
#define REPLAY_MODE {int(mode)}
#define REPLAY_REAL_FIELDS {int(real_fields)}
#define REPLAY_COUNT {len(rows)}L
#ifdef PSYM_KNEE_DOUBLE
typedef uint64_t replay_bits;
#else
typedef uint32_t replay_bits;
#endif
typedef struct {{ int32_t op; int32_t arg; replay_bits v[4]; }} replay_record;
static const replay_record replay_records[{len(rows)}] = {{
#ifdef PSYM_KNEE_DOUBLE
{table(False)}
#else
{table(True)}
#endif
}};
#endif
"""
    path.write_text(text)
    return path


def mirror_lines(config: KneeControllerConfig, rows, single: bool, mode: int = 1) -> list[str]:
    """The lines ``replay.c`` must print, predicted by the Python controller (float32 for the float build)."""
    mirror = PythonMirror(config, single=single)
    mirror.values["mode"] = mode
    real = np.float32 if single else np.float64
    lines = []
    with np.errstate(over="ignore", invalid="ignore"):
        for k, (op, arg, v) in enumerate(rows):
            v = tuple(real(x) for x in v)  # the inputs as the C build holds them
            code, state, out = mirror.apply(op, arg, v)
            lines.append(f"{k} {code} {int(state.fault)} {int(out.saturated)} {_bits(out.torque, single)} "
                         f"{_bits(out.voltage, single)} " + " ".join(_bits(m, single) for m in state.memory))
    return [*lines, f"end {len(rows)}"]


# --------------------------------------------------------------------------- builds

def _run(cmd, **kwargs) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, check=False, **kwargs)
    if proc.returncode != 0 or proc.stderr.strip():
        raise RuntimeError(f"{' '.join(str(c) for c in cmd)}\n{proc.stderr}")
    return proc


def precision_flags(precision: str) -> list[str]:
    return list(PRECISIONS[precision])


@dataclass(frozen=True)
class CrossBuild:
    """The controller object (with its ``.su`` stack-usage file) of one target and precision."""

    target: Target
    precision: str
    obj: Path
    stack_usage: Path


def compile_controller(target: Target, precision: str, out: Path, source_dir: Path | None = None,
                       extra=()) -> CrossBuild:
    """``knee_controller.c`` cross-compiled, strict, with ``-fstack-usage`` (and ``extra`` flags)."""
    source_dir = source_dir or generated_dir() / "c"
    out.mkdir(parents=True, exist_ok=True)
    obj = out / f"knee_controller_{target.name}_{precision}.o"
    _run(["arm-none-eabi-gcc", *target.cpu, *STRICT, *precision_flags(precision), *OPT, *extra,
          "-ffunction-sections", "-fdata-sections", "-fstack-usage", f"-I{source_dir}", "-c", source_dir / "knee_controller.c", "-o", obj])
    return CrossBuild(target, precision, obj, obj.with_suffix(".su"))


def link_replay(build: CrossBuild, header_dir: Path, out: Path, name: str, source_dir: Path | None = None) -> Path:
    """The replay driver of ``header_dir/replay_data.h`` linked with the controller object: an ELF."""
    source_dir = source_dir or generated_dir() / "c"
    cpu, prec = build.target.cpu, precision_flags(build.precision)
    stem = out / f"{name}_{build.target.name}_{build.precision}"
    objs = []
    for src in ("startup.c", "replay.c"):
        obj = stem.with_name(f"{stem.name}_{Path(src).stem}.o")
        _run(["arm-none-eabi-gcc", *cpu, *STRICT, *prec, *OPT, "-ffunction-sections", "-fdata-sections",
              f"-I{source_dir}", f"-I{header_dir}", "-c", TARGET_DIR / src, "-o", obj])
        objs.append(obj)
    elf = stem.with_suffix(".elf")
    _run(["arm-none-eabi-gcc", *cpu, "--specs=rdimon.specs", "-nostartfiles", "-T", TARGET_DIR /
          build.target.linker_script, "-Wl,--gc-sections", *objs, build.obj, "-lm", "-o", elf])
    return elf


def run_qemu(target: Target, elf: Path, log: Path | None = None) -> list[str]:
    """Run ``elf`` on the emulated target; its semihosting stdout as lines. With ``log``, every executed
    instruction is logged there (``-singlestep -d exec,nochain``: one translation block per instruction)."""
    cmd = ["qemu-system-arm", "-M", target.machine, "-nographic", "-monitor", "none", "-serial", "none",
           "-semihosting-config", "enable=on,target=native", "-kernel", elf]
    if log is not None:
        cmd += ["-singlestep", "-d", "exec,nochain", "-D", log]
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, check=False,
                          timeout=QEMU_TIMEOUT)
    if proc.returncode != 0:
        raise RuntimeError(f"{target.name}: exit status {proc.returncode}\n{proc.stderr}\n{proc.stdout[-2000:]}")
    return proc.stdout.splitlines()


def run_host(header_dir: Path, precision: str, out: Path, source_dir: Path | None = None) -> list[str]:
    """The same replay driver built for the host (strict) and run; its stdout as lines."""
    source_dir = source_dir or generated_dir() / "c"
    cc = find_compiler()
    if cc is None:
        raise RuntimeError("no host C compiler")
    exe = out / f"replay_host_{precision}"
    _run([cc, *STRICT, *precision_flags(precision), *OPT, f"-I{source_dir}", f"-I{header_dir}",
          TARGET_DIR / "replay.c", source_dir / "knee_controller.c", "-o", exe])
    return subprocess.run([str(exe)], capture_output=True, text=True, check=True, timeout=60).stdout.splitlines()


# --------------------------------------------------------------------------- measurements

def code_size(obj: Path) -> dict[str, int]:
    """``arm-none-eabi-size`` of an object: text, data, bss [bytes]."""
    line = _run(["arm-none-eabi-size", obj]).stdout.splitlines()[1].split()
    return {"text": int(line[0]), "data": int(line[1]), "bss": int(line[2])}


def stack_usage(su: Path) -> dict[str, tuple[int, str]]:
    """``{function: (bytes, qualifier)}`` from a ``-fstack-usage`` file."""
    usage = {}
    for line in su.read_text().splitlines():
        where, size, kind = line.rsplit("\t", 2)
        usage[where.rsplit(":", 1)[-1]] = (int(size), kind)
    return usage


@dataclass(frozen=True)
class Disassembly:
    """Instructions of an ELF: ``{address: (mnemonic, size [bytes])}`` and function addresses by name."""

    instructions: dict[int, tuple[str, str, int]]
    functions: dict[str, int]
    step_returns: frozenset[int]


_INSN = re.compile(r"^\s*([0-9a-f]+):\s+((?:[0-9a-f]{4}\s?)+)\s+(\S+)\s*(.*)$")
_FUNC = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")


def disassemble(elf: Path) -> Disassembly:
    """Parse ``arm-none-eabi-objdump -d``; the step's return addresses are those after each ``bl psym_knee_step``."""
    text = _run(["arm-none-eabi-objdump", "-d", elf]).stdout
    instructions, functions, returns = {}, {}, set()
    for line in text.splitlines():
        if m := _FUNC.match(line):
            functions[m.group(2)] = int(m.group(1), 16)
        elif m := _INSN.match(line):
            address, raw, mnemonic, operands = int(m.group(1), 16), m.group(2).split(), m.group(3), m.group(4)
            size = 2 * len(raw) if all(len(r) == 4 for r in raw) else sum(len(r) for r in raw) // 2
            instructions[address] = (mnemonic, operands, size)
    for address, (mnemonic, operands, size) in instructions.items():
        if mnemonic.startswith("bl") and "<psym_knee_step>" in operands:
            returns.add(address + size)
        elif mnemonic.startswith("b") and "<psym_knee_step>" in operands:  # a tail call returns where its caller's call returns
            raise RuntimeError("psym_knee_step is tail-called; the trace cannot delimit its calls")
    return Disassembly(instructions, functions, frozenset(returns))


_TRACE = re.compile(r"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/")


def executed_pcs(lines):
    """The guest program counter of every executed translation block of a ``-d exec,nochain`` log (an iterable
    of its lines), one at a time."""
    for line in lines:
        if m := _TRACE.match(line):
            yield int(m.group(1), 16)


def run_traced(target: Target, elf: Path, workdir: Path, dis: Disassembly) -> tuple[list[str], list[list[int]]]:
    """Run ``elf`` with every instruction logged (``-singlestep -d exec,nochain``) into a FIFO read as it is
    written (a full swing's log would be hundreds of MB); returns the program's output lines and the trace of
    each call of ``psym_knee_step`` (:func:`step_traces`)."""
    import threading

    fifo = workdir / f"trace_{target.name}_{os.getpid()}.fifo"
    if fifo.exists():
        fifo.unlink()
    os.mkfifo(fifo)
    result: dict = {}

    def read():
        try:
            with open(fifo) as fh:
                result["calls"] = step_traces(executed_pcs(fh), dis)
        except (RuntimeError, OSError, KeyError, ValueError) as exc:  # re-raised in the caller's thread
            result["error"] = exc

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    stdout = workdir / f"trace_{target.name}_{os.getpid()}.out"
    cmd = ["qemu-system-arm", "-M", target.machine, "-nographic", "-monitor", "none", "-serial", "none",
           "-semihosting-config", "enable=on,target=native", "-kernel", elf,
           "-singlestep", "-d", "exec,nochain", "-D", fifo]
    try:
        with open(stdout, "w") as out:
            proc = subprocess.run([str(c) for c in cmd], stdout=out, stderr=subprocess.PIPE, text=True,
                                  check=False, timeout=QEMU_TIMEOUT)
    finally:
        if reader.is_alive() and "calls" not in result:
            # QEMU ended (or timed out) without opening the log: unblock the reader's open()
            with open(fifo, "w"):
                pass
        reader.join(timeout=60)
        fifo.unlink()
    if proc.returncode != 0:
        raise RuntimeError(f"{target.name}: exit status {proc.returncode}\n{proc.stderr}")
    if "error" in result:
        raise result["error"]
    return stdout.read_text().splitlines(), result["calls"]


_CONDITIONS = ("eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le", "al")
_BRANCHES = ("b", "bl", "blx", "bx", "cbz", "cbnz", "tbb", "tbh")
_CONDITIONAL = frozenset((*_BRANCHES, "pop", "push", "ldr", "ldrb", "ldrh", "ldrd", "str", "strb", "strh", "strd",
                          "ldm", "stm", "mov", "movs", "mvn", "add", "adds", "sub", "subs", "rsb", "orr", "orrs",
                          "and", "ands", "eor", "cmp", "cmn", "lsl", "lsls", "lsr", "lsrs", "asr", "asrs", "vmov",
                          "vneg", "vabs", "vadd", "vsub", "vmul", "vdiv", "vldr", "vstr", "vcmp", "vcmpe"))


def _base(mnemonic: str) -> str:
    """The operation without width qualifier and condition (``bleq`` -> ``bl``, ``bne.n`` -> ``b``)."""
    base = mnemonic.split(".")[0]
    if base not in _CONDITIONAL and len(base) > 2 and base[-2:] in _CONDITIONS and base[:-2] in _CONDITIONAL:
        return base[:-2]
    return base


def _is_branch(mnemonic: str) -> bool:
    return _base(mnemonic) in _BRANCHES


def _skipped(mnemonic: str, operands: str, taken: bool) -> bool:
    """A conditional (IT-block) instruction that writes pc and fell through: its condition failed, it did not
    execute (a skipped conditional instruction that does not write pc cannot be told apart in the trace)."""
    return (not taken and mnemonic.split(".")[0] != _base(mnemonic) and _base(mnemonic) not in _BRANCHES
            and _writes_pc(mnemonic, operands))


def _writes_pc(mnemonic: str, operands: str) -> bool:
    """Whether an instruction can change the flow (a branch, or a load, pop or move into pc)."""
    if _is_branch(mnemonic):
        return True
    destination = operands.split(";")[0]
    return (mnemonic.startswith(("pop", "ldm")) and "pc" in destination) or (
        mnemonic.startswith(("ldr", "mov", "add")) and destination.split(",")[0].strip() == "pc")


def step_traces(pcs: list[int], dis: Disassembly) -> list[list[int]]:
    """The instructions of each call of ``psym_knee_step`` (its callees included: check_config, the soft-float
    routines of libgcc), from its entry to the return into the caller; each list ends with the return address
    (not an instruction of the call: it tells whether the last instruction branched).

    Checks that every logged block is one instruction (``-singlestep``): each instruction either falls through
    to the next or is one that can branch; else :class:`RuntimeError`.
    """
    entry = dis.functions["psym_knee_step"]
    calls, current = [], None
    for pc in pcs:
        if current is None:
            if pc == entry:
                current = [pc]
        else:
            current.append(pc)
            if pc in dis.step_returns:
                calls.append(current)
                current = None
    if current is not None:
        raise RuntimeError("the trace ends inside psym_knee_step")
    for trace in calls:
        for pc, following in pairwise(trace):
            mnemonic, operands, size = dis.instructions[pc]
            if following != pc + size and not _writes_pc(mnemonic, operands):
                raise RuntimeError(f"0x{pc:x} {mnemonic} {operands} is followed by 0x{following:x}: a block of "
                                   "more than one instruction (is -singlestep on?)")
    return calls


def _register_count(operands: str) -> int:
    """Registers in a ``{...}`` list (a d register counts as two words)."""
    inside = operands[operands.find("{") + 1:operands.find("}")]
    count = 0
    for item in (x.strip() for x in inside.split(",") if x.strip()):
        if "-" in item:
            lo, hi = item.split("-")
            n = int(hi[1:]) - int(lo[1:]) + 1
        else:
            lo, n = item, 1
        count += 2 * n if lo.startswith("d") else n
    return count


def cycles(trace: list[int], dis: Disassembly, core: str) -> int:
    """Cycle estimate of one traced call (``trace`` as from :func:`step_traces`) on ``core``.

    Per-instruction timings of the Cortex-M4 (ARM DDI 0439B, tables 3-1 and 7-1) and Cortex-M0+ (ARM DDI 0484C,
    table 3-1) technical reference manuals, assuming zero wait states (code and data in single-cycle memory), no
    interrupt during the step (so no FPU lazy stacking), loads not pipelined (2 cycles each, an upper bound on
    the M4), a taken branch reloading the pipeline (M4: +1 cycle for an immediate target, +2 for a register
    target; M0+: 2 cycles, BL 3), and on the M0+ the single-cycle multiplier.
    """
    total = 0
    for pc, following in pairwise(trace):
        mnemonic, operands, size = dis.instructions[pc]
        base = _base(mnemonic)
        taken = following != pc + size
        n = _register_count(operands) if "{" in operands else 0
        if _skipped(mnemonic, operands, taken):
            total += 1  # an IT-block instruction whose condition failed
            continue
        if core == "cortex-m4f":
            if base in ("vdiv", "vsqrt"):
                c = 14
            elif base in ("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"):
                c = 3
            elif base in ("vldr", "vstr"):
                c = 2
            elif base in ("vpush", "vpop") or base.startswith(("vldm", "vstm")):
                c = 1 + n
            elif base in ("sdiv", "udiv"):
                c = 12
            elif base in ("push", "pop") or base.startswith(("ldm", "stm")):
                c = 1 + n + (2 if taken else 0)
            elif base in ("ldrd", "strd"):
                c = 3
            elif base.startswith(("ldr", "str")):
                c = 2 + (2 if taken else 0)
            elif base in ("bx", "blx"):
                c = 3
            elif _is_branch(mnemonic):
                c = 2 if taken else 1
            else:
                c = 1
        elif core == "cortex-m0plus":
            if base in ("push",) or base.startswith(("ldm", "stm")):
                c = 1 + n
            elif base == "pop":
                c = 1 + n + (2 if taken else 0)
            elif base.startswith(("ldr", "str")):
                c = 2
            elif base == "bl":
                c = 3
            elif base in ("bx", "blx"):
                c = 2
            elif _is_branch(mnemonic):
                c = 2 if taken else 1
            else:
                c = 1
        else:
            raise ValueError(core)
        total += c
    return total


_IMMEDIATE = re.compile(r"#(\d+)\s*$")
_PRE_INDEX = re.compile(r"\[sp, #(-?\d+)\]!")
_POST_INDEX = re.compile(r"\[sp\], #(-?\d+)")


def stack_depth(trace: list[int], dis: Disassembly) -> int:
    """The deepest the stack went below its entry value during one traced call [bytes], callees included
    (libgcc's soft-float routines too, which ``-fstack-usage`` does not see): the executed pushes, pops and
    ``sp`` adjustments replayed. A conditional push or pop that did not execute (inside an IT block) is not
    told apart; the depth must be back to 0 at the return, else :class:`RuntimeError`."""
    depth = peak = 0
    for pc, following in pairwise(trace):
        mnemonic, operands, size = dis.instructions[pc]
        base, ops = _base(mnemonic), operands.split(";")[0].split("@")[0].strip()
        dest = ops.split(",")[0].strip()
        if _skipped(mnemonic, operands, following != pc + size):
            continue
        if base in ("push", "vpush") or (base.startswith("stmdb") and dest == "sp!"):
            depth += 4 * _register_count(ops)
        elif base in ("pop", "vpop") or (base.startswith("ldmia") and dest == "sp!"):
            depth -= 4 * _register_count(ops)
        elif base.startswith(("sub", "add")) and dest == "sp" and (m := _IMMEDIATE.search(ops)):
            depth += int(m.group(1)) * (1 if base.startswith("sub") else -1)
        elif (m := _PRE_INDEX.search(ops)) or (m := _POST_INDEX.search(ops)):
            depth -= int(m.group(1))
        elif dest in ("sp", "sp!"):
            raise RuntimeError(f"0x{pc:x} {mnemonic} {operands}: a change of sp the replay does not model")
        peak = max(peak, depth)
    if depth != 0:
        raise RuntimeError(f"the stack replay ends {depth} bytes off at the return")
    return peak
