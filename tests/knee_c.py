"""Build and drive the generated knee controller in C, and its Python mirror, record by record (tests only)."""

from __future__ import annotations

import math
import subprocess
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from prosthesis_sym.codegen.controller_c import config_fields
from prosthesis_sym.control.knee import (ControllerOutput, ControllerState, KneeControllerConfig, config_values,
                                        initial_state, step_values)
from prosthesis_sym.runtime.functions import find_compiler, generated_dir

DRIVER = Path(__file__).with_name("c") / "knee_driver.c"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion"]
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"]
PRECISIONS = {"float": [], "double": ["-DPSYM_KNEE_DOUBLE"]}

OP_STEP, OP_INIT, OP_FIELD, OP_MODE, OP_MEMORY = range(5)
RECORD = np.dtype([("op", "<i4"), ("arg", "<i4"), ("v", "<f8", 4)])


def result_dtype(memory: int) -> np.dtype:
    return np.dtype([("code", "<i4"), ("fault", "<i4"), ("saturated", "<i4"), ("pad", "<i4"),
                     ("torque", "<f8"), ("voltage", "<f8"), ("memory", "<f8", memory)])


def build(tmp_path: Path, config: KneeControllerConfig, precision: str = "double", flags=(),
          source_dir: Path | None = None, name: str = "driver") -> Path:
    """Compile the driver against the controller C in ``source_dir`` (default generated/c); returns the executable."""
    source_dir = source_dir or generated_dir() / "c"
    exe = tmp_path / f"{name}_{precision}"
    cmd = [find_compiler(), *STRICT, *PRECISIONS[precision], *flags, f"-DREAL_FIELDS={len(config_fields(config))}",
           f"-I{source_dir}", str(DRIVER), str(source_dir / "knee_controller.c"), "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or proc.stderr:
        raise RuntimeError(proc.stderr)
    return exe


def records(rows) -> np.ndarray:
    """``[(op, arg, (v0, v1, v2, v3)), ...]`` as the driver's binary records."""
    out = np.zeros(len(rows), RECORD)
    for i, (op, arg, v) in enumerate(rows):
        out[i] = (op, arg, tuple(v) + (0.0,) * (4 - len(v)))
    return out


def run_batch(exe: Path, recs: np.ndarray, memory: int, mode: int = 1) -> np.ndarray:
    """All records through the driver at once; the results, one per record."""
    proc = subprocess.run([str(exe), str(mode)], input=recs.tobytes(), capture_output=True, timeout=600)
    if proc.returncode != 0 or b"runtime error" in proc.stderr or b"Sanitizer" in proc.stderr:
        raise RuntimeError(proc.stderr.decode(errors="replace"))
    return np.frombuffer(proc.stdout, result_dtype(memory))


class Interactive:
    """The driver kept running, one record at a time (for closed loops)."""

    def __init__(self, exe: Path, memory: int, mode: int = 1):
        self.dtype = result_dtype(memory)
        self.proc = subprocess.Popen([str(exe), str(mode)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE)

    def send(self, op: int, arg: int = 0, v=(0.0, 0.0, 0.0, 0.0)):
        self.proc.stdin.write(records([(op, arg, v)]).tobytes())
        self.proc.stdin.flush()
        data = self.proc.stdout.read(self.dtype.itemsize)
        if len(data) != self.dtype.itemsize:
            raise RuntimeError(self.proc.stderr.read().decode(errors="replace"))
        return np.frombuffer(data, self.dtype)[0]

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=30)
        err = self.proc.stderr.read().decode(errors="replace")
        if self.proc.returncode != 0 or "runtime error" in err or "Sanitizer" in err:
            raise RuntimeError(err)


@dataclass
class PythonMirror:
    """The Python controller driven by the same records as the C driver (configuration as raw values)."""

    config: KneeControllerConfig
    single: bool = False

    def __post_init__(self):
        self.values = dict(config_values(self.config, self.single))
        self.names = [name for name, _, _ in config_fields(self.config)]
        self.state = initial_state(self.config)
        self.out = ControllerOutput(0.0, 0.0, False, False)
        self.real = np.float32 if self.single else float

    def apply(self, op: int, arg: int, v) -> tuple[int, ControllerState, ControllerOutput]:
        code = 0
        if op == OP_STEP:
            self.state, self.out = step_values(self.values, self.state, *v, single=self.single,
                                               law_type=type(self.config.feedback))
            code = int(self.out.fault)
        elif op == OP_INIT:
            from prosthesis_sym.control.knee import check_values
            code = check_values(self.values)
            self.state = ControllerState(tuple(self.real(0.0) for _ in self.state.memory), code != 0)
        elif op == OP_FIELD:
            self.values[self.names[arg]] = self.real(v[0])
        elif op == OP_MODE:
            self.values["mode"] = arg
        elif op == OP_MEMORY:
            memory = list(self.state.memory)
            memory[arg] = self.real(v[0])
            self.state = replace(self.state, memory=tuple(memory))
        return code, self.state, self.out


def fault_rows(config: KneeControllerConfig) -> list[tuple]:
    """Valid and invalid inputs, configurations and states interleaved, with re-arming (host and target suites)."""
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
    for name in ("Ts", "Kp", "Ki", "torque_limit", "moment_arm", "v_max", "alpha_b", "phidot_max"):
        i = names.index(name)
        for bad in (math.nan, math.inf, 0.0, -1.0):
            rows += [(OP_FIELD, i, (bad,)), (OP_STEP, 0, ok), (OP_INIT, 0, ()), (OP_STEP, 0, ok),
                     (OP_FIELD, i, (defaults[name],)), (OP_INIT, 0, ()), (OP_STEP, 0, ok)]
    rows += [(OP_MODE, 7, ()), (OP_STEP, 0, ok), (OP_INIT, 0, ()), (OP_MODE, 0, ()), (OP_INIT, 0, ()),
             (OP_STEP, 0, ok), (OP_MODE, 1, ()), (OP_INIT, 0, ()), (OP_STEP, 0, ok)]
    return rows
