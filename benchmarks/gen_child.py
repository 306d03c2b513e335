"""Child process of rows (c), (e) and (f): ``python -m benchmarks.gen_child MODE ...``; prints one JSON line.

Modes:
  generate OUT          derivation, code generation (all of generated/) and compilation, from scratch
  chain N OUT           the leg functions of an N-segment chain: derive, generate C, compile, one call
  pydy N                PyDy: KanesMethod derivation, cython backend, one call
  casadi_codegen OUT    CasADi's C generation of leg_ode alone + gcc (the "CasADi generate + gcc" peer)
  simulate WHAT         one simulation (leg | damper | gait), for its peak memory
"""

from __future__ import annotations

import json
import sys
import time

T_START = time.perf_counter()


def _one_call(library, segments):
    import functools
    import timeit

    import numpy as np

    from prosthesis_sym.runtime.fastcall import CompiledFunction

    from . import models

    f = CompiledFunction("leg_ode", library)
    x, u, p = models.leg_points(3, segments)
    f.inputs[2][:] = p
    ref = models.leg_reference(x, u, p, segments)
    got = np.array([np.array(f(a, b, None)) for a, b in zip(x, u)])
    err = models.relative_error(got, ref)
    assert err < 1e-12, err
    f.inputs[0][:], f.inputs[1][:] = x[0], u[0]
    n = 100000
    call = min(timeit.repeat(f.call, number=n, repeat=5)) / n
    copy = min(timeit.repeat(functools.partial(f, x[0], u[0], None), number=n, repeat=5)) / n
    return {"one_call_us": call * 1e6, "one_call_copy_us": copy * 1e6, "check_error": err}


def generate(out):
    from pathlib import Path

    t_import = time.perf_counter()
    from prosthesis_sym.codegen.generate import generate as gen
    from prosthesis_sym.runtime.functions import build_shared_library
    from prosthesis_sym.symbolic.damper import derive_damper
    from prosthesis_sym.symbolic.leg import derive_leg

    t0 = time.perf_counter()
    derive_leg(2)
    derive_damper()
    t1 = time.perf_counter()
    gen(out, force=True)  # the derivations above are cached: this is translation, CSE, C and the documents
    t2 = time.perf_counter()
    build_shared_library(Path(out) / "c" / "prosthesis_model.c", out_dir=Path(out) / "build")
    t3 = time.perf_counter()
    return {"imports_s": t0 - T_START, "derivation_s": t1 - t0, "codegen_s": t2 - t1, "compile_s": t3 - t2,
            "total_s": t3 - T_START, "in_process_import_s": t0 - t_import}


def chain(n, out):
    from pathlib import Path

    from prosthesis_sym.codegen import generate as gen
    from prosthesis_sym.codegen.functions import leg_functions
    from prosthesis_sym.runtime.functions import build_shared_library
    from prosthesis_sym.symbolic.leg import derive_leg

    t0 = time.perf_counter()
    derive_leg(n)
    t1 = time.perf_counter()
    specs = leg_functions(n)
    files = gen._c_sources(specs, "benchmark")
    source = Path(out) / "prosthesis_model.c"
    source.parent.mkdir(parents=True, exist_ok=True)
    source.write_bytes(files["c/prosthesis_model.c"])
    t2 = time.perf_counter()
    library = build_shared_library(source, out_dir=Path(out))
    t3 = time.perf_counter()
    return {"derivation_s": t1 - t0, "codegen_s": t2 - t1, "compile_s": t3 - t2, "generation_s": t3 - t0,
            **_one_call(library, n)}


def pydy(n):
    import timeit

    import numpy as np

    from . import models

    t0 = time.perf_counter()
    leg = models.pydy_leg(n)
    t1 = time.perf_counter()
    x, u, p = models.leg_points(3, n)
    err = models.relative_error(np.array([leg(a, b, p) for a, b in zip(x, u)]), models.leg_reference(x, u, p, n))
    assert err < 1e-12, err
    stacked = np.concatenate([x[0, 0::2], x[0, 1::2]])
    number = 20000
    call = min(timeit.repeat(lambda: leg.rhs(stacked, 0.0, u[0], p), number=number, repeat=5)) / number
    return {"derivation_s": leg.derivation_s, "codegen_s": leg.generation_s, "generation_s": t1 - t0,
            "one_call_us": call * 1e6, "check_error": err}


def casadi_codegen(out):
    import subprocess
    from pathlib import Path

    import casadi as ca

    from prosthesis_sym.codegen.functions import leg_functions

    func = leg_functions(2)[0].function
    t0 = time.perf_counter()
    gen = ca.CodeGenerator("peer_leg_ode.c")
    gen.add(func)
    Path(out).mkdir(parents=True, exist_ok=True)
    gen.generate(str(out) + "/")
    t1 = time.perf_counter()
    subprocess.run(["gcc", "-O2", "-fPIC", "-shared", "-o", f"{out}/peer.so", f"{out}/peer_leg_ode.c", "-lm"],
                   check=True)
    t2 = time.perf_counter()
    return {"codegen_s": t1 - t0, "compile_s": t2 - t1, "generation_s": t2 - t0}


def simulate(what):
    import numpy as np

    from prosthesis_sym.parameters import damper_preset, leg_preset

    t0 = time.perf_counter()
    if what == "leg":
        from prosthesis_sym.runtime.fastcall import StepAccumulator

        from .row_simulate import LEG_X0

        StepAccumulator("leg_rk4_step")(LEG_X0, 4000, 4, np.zeros(2), leg_preset().vector(), [0.0025])
    elif what == "gait":
        from prosthesis_sym.parameters import load_parameters
        from prosthesis_sym.runtime.gait import simulate_swing

        simulate_swing(load_parameters(), "semi-active", 1)
    else:
        from prosthesis_sym.runtime.damper import simulate_cycle

        simulate_cycle(damper_preset(), 1.5, cycles=5)
    return {"wall_s": time.perf_counter() - t0}


def main(argv):
    mode, *args = argv
    if mode == "generate":
        result = generate(args[0])
    elif mode == "chain":
        result = chain(int(args[0]), args[1])
    elif mode == "pydy":
        result = pydy(int(args[0]))
    elif mode == "casadi_codegen":
        result = casadi_codegen(args[0])
    elif mode == "simulate":
        result = simulate(args[0])
    else:
        raise SystemExit(f"unknown mode {mode!r}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
