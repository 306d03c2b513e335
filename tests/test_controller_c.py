"""The generated knee controller in C: strict and sanitized builds, closed loop equal to Python, fail-safe."""

from __future__ import annotations

import math
import subprocess

import pytest

from prosthesis_sym.control.knee import (ControllerOutput, ControllerState, controller_config, controller_step,
                                        initial_state)
from prosthesis_sym.parameters import load_parameters
from prosthesis_sym.runtime.functions import find_compiler, generated_dir
from prosthesis_sym.runtime.gait import simulate_swing, swing_metrics

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"]

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "knee_controller.h"

/* Reads "phi_ref phi phidot tau_ff" per line (hex or decimal floats, nan, inf), or "R" to reset;
   prints "torque voltage saturated fault integral" with %a, so no digit is lost. */
int main(int argc, char **argv) {
    knee_controller_config cfg;
    knee_controller_state st;
    knee_controller_output out;
    char line[512];
    knee_controller_default_config(&cfg, argc > 1 ? atoi(argv[1]) : KNEE_MODE_SEMI_ACTIVE);
    knee_controller_init(&st);
    while (fgets(line, sizeof line, stdin)) {
        char *p = line;
        double in[4];
        int i;
        if (line[0] == 'R') {
            knee_controller_init(&st);
            printf("ok\n");
            fflush(stdout);
            continue;
        }
        for (i = 0; i < 4; i++) {
            in[i] = strtod(p, &p);
        }
        knee_controller_step(&st, &cfg, (knee_real)in[0], (knee_real)in[1], (knee_real)in[2], (knee_real)in[3], &out);
        printf("%a %a %d %d %a\n", (double)out.torque, (double)out.voltage, out.saturated, out.fault,
               (double)st.integral);
        fflush(stdout);
    }
    return 0;
}
"""


def _compile(tmp_path, flags, name="driver"):
    source = generated_dir() / "c" / "knee_controller.c"
    driver = tmp_path / "driver.c"
    driver.write_text(DRIVER)
    exe = tmp_path / name
    cmd = [find_compiler(), *STRICT, *flags, f"-I{source.parent}", str(driver), str(source), "-o", str(exe), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    return exe


class CController:
    """The compiled driver, one sample per line through a pipe."""

    def __init__(self, exe, mode=1):
        self.proc = subprocess.Popen([str(exe), str(mode)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, bufsize=1)

    def step(self, *inputs):
        self.proc.stdin.write(" ".join(float(v).hex() for v in inputs) + "\n")
        self.proc.stdin.flush()
        fields = self.proc.stdout.readline().split()
        assert len(fields) == 5, self.proc.stderr.read() if self.proc.poll() is not None else fields
        torque, voltage, sat, fault, integral = fields
        return ControllerOutput(float.fromhex(torque), float.fromhex(voltage), bool(int(sat)),
                                bool(int(fault))), float.fromhex(integral)

    def reset(self):
        self.proc.stdin.write("R\n")
        self.proc.stdin.flush()
        assert self.proc.stdout.readline().strip() == "ok"

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=10)
        err = self.proc.stderr.read()
        assert self.proc.returncode == 0, err
        assert "runtime error" not in err and "AddressSanitizer" not in err, err


@needs_cc
@pytest.mark.parametrize("flags", [[], ["-DKNEE_CONTROLLER_FLOAT"]], ids=["double", "float"])
def test_knee_controller_compiles_clean_with_strict_flags(tmp_path, flags):
    source = generated_dir() / "c" / "knee_controller.c"
    proc = subprocess.run([find_compiler(), *STRICT, *flags, "-c", str(source), "-o", str(tmp_path / "k.o")],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def test_knee_controller_uses_no_heap_no_globals_and_only_math_h():
    text = (generated_dir() / "c" / "knee_controller.c").read_text()
    body = text.split("*/", 1)[1]
    includes = [line for line in body.splitlines() if line.startswith("#include")]
    assert includes == ['#include "knee_controller.h"', "#include <math.h>"]
    for banned in ("malloc", "calloc", "free(", "printf", "static double", "static float"):
        assert banned not in body
    top_level = [line for line in body.splitlines() if line and not line[0].isspace() and line.endswith(";")]
    assert top_level == [], top_level  # no file-scope variables
    head = (generated_dir() / "c" / "knee_controller.h").read_text()
    assert "Ts = 0.001 s" in head and "Call sequence" in head and "[rad/s]" in head


@needs_cc
def test_c_controller_equals_python_in_the_closed_loop_over_a_gait_cycle(tmp_path):
    exe = _compile(tmp_path, SANITIZE, "driver_asan")
    c = CController(exe, mode=1)
    worst = [0.0]

    def c_step(config, state, phi_ref, phi, phidot, tau_ff):
        new_py, out_py = controller_step(config, state, phi_ref, phi, phidot, tau_ff)
        out_c, integral_c = c.step(phi_ref, phi, phidot, tau_ff)
        for a, b in ((out_c.torque, out_py.torque), (out_c.voltage, out_py.voltage),
                     (integral_c, new_py.memory[0])):
            worst[0] = max(worst[0], abs(a - b))
        assert (out_c.saturated, out_c.fault) == (out_py.saturated, out_py.fault)
        return ControllerState((integral_c,), out_c.fault), out_c  # the C controller drives the loop

    params = load_parameters()
    run_c = simulate_swing(params, "semi-active", 1, step=c_step)
    c.close()
    run_py = simulate_swing(params, "semi-active", 1)
    assert run_c.time.size > 350  # the whole swing at 1 kHz
    assert worst[0] <= 1e-12
    assert max(abs(a - b) for a, b in zip(run_c.voltage, run_py.voltage)) <= 1e-12
    assert max(abs(a - b) for a, b in zip(run_c.phi, run_py.phi)) <= 1e-12
    assert 0.0 < swing_metrics(run_c).mean_voltage < params.damper.v_max  # the law was really exercised


@needs_cc
def test_c_controller_torque_mode_matches_python_and_saturates(tmp_path):
    exe = _compile(tmp_path, [], "driver_plain")
    c = CController(exe, mode=0)
    params = load_parameters()
    config = controller_config(params.leg, params.damper, params.knee, "torque")
    state = initial_state(config)
    for k in range(200):
        phi_ref, phi, phidot, tau_ff = 0.5, 0.5 + 0.01 * k, 1.0, 0.1 * k  # the error grows into saturation
        state, out_py = controller_step(config, state, phi_ref, phi, phidot, tau_ff)
        out_c, integral_c = c.step(phi_ref, phi, phidot, tau_ff)
        assert abs(out_c.torque - out_py.torque) <= 1e-12 and abs(integral_c - state.memory[0]) <= 1e-12
        assert out_c.voltage == 0.0
    assert out_c.saturated and out_c.torque == config.torque_limit
    c.close()


@needs_cc
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("position", range(4))
def test_c_controller_fails_safe_on_nan_and_inf(tmp_path, bad, position):
    exe = _compile(tmp_path, SANITIZE, "driver_asan")
    c = CController(exe, mode=1)
    ok, _ = c.step(0.7, 0.6, -3.0, -4.0)  # extending past the reference: the damper brakes
    assert not ok.fault and ok.voltage > 0.0
    inputs = [0.7, 0.6, -3.0, -4.0]
    inputs[position] = bad
    out, _ = c.step(*inputs)
    assert out.fault and out.voltage == 0.0 and out.torque == 0.0
    latched, _ = c.step(0.7, 0.6, -3.0, -4.0)
    assert latched.fault and latched.voltage == 0.0  # latched until the caller re-initializes
    c.reset()
    again, _ = c.step(0.7, 0.6, -3.0, -4.0)
    assert not again.fault and again.voltage == ok.voltage
    c.close()


def test_python_controller_fails_safe_the_same_way():
    params = load_parameters()
    config = controller_config(params.leg, params.damper, params.knee)
    state, out = controller_step(config, initial_state(config), 0.7, math.nan, -3.0, -4.0)
    assert state.fault and out.fault and out.voltage == 0.0
    _, out = controller_step(config, state, 0.7, 0.8, -3.0, -4.0)
    assert out.fault and out.voltage == 0.0
