"""The whole sampled walk in one C call: events, fault, controller and RK4 (``templates/walk_loop.c``).

:func:`prosthesis_sym.simulate.walk.simulate_walk` runs its loop in Python,
one ctypes call of :class:`~.walking.WalkStepper` per 1 ms sample and the
controller's Python print in between. :class:`WalkLoop` is the same loop in
C: the translation unit is ``walk_rk4.c`` (the loaded leg's RK4 with the
wearer, rendered as for the stepper) followed by ``walk_loop.c`` (the loop),
which ``#include``\\ s the generated, verified ``generated/c/walk_controller.c``
(``psym_walk_step``, in float or, with ``PSYM_WALK_DOUBLE``, double), so the
phase-aware controller in the loop is the device's C. The passive
controllers are a constant voltage. The knee is the paper's damper (``walk_mr_*``)
or the rotary MR knee (``walk_rotary_*``), one compiled loop each. The loop's operations are
``simulate_walk``'s, in the same order, so the walk is the same to the bit
(``tests/simulate/test_walk_c_loop.py``).

No SymPy.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from ...control.walk import CONFIG_FIELDS
from ...model import layout
from ...runtime.fastcall.driver import compile_driver, compiled_library, generated_source, signature
from ...runtime.functions import verified_file
from ...templates import render
from .stepper import WALK_TAGS, WALK_TEMPLATES, WearerSeries

__all__ = [
    "WalkLoop",
    "WalkLoopResult",
    "SETUP_FIELDS",
    "PRECISIONS",
    "KIND_PHASE_AWARE",
    "KIND_CONSTANT",
    "MODE_PLAIN",
    "MODE_RECORD",
    "MODE_RESUME",
    "LOOP_FLAGS",
]

SETUP_FIELDS = (
    "Ts",
    "h",
    "substeps",
    "n_max",
    "strides",
    "weight",
    "hip_height",
    "fallen",
    "loaded",
    "contact_off",
    "contact_on",
    "stride_time",
    "speed",
    "omega",
    "kind",
    "voltage",
    "fault_stride",
    "fault_at",
    "start_resistance",
    "stalled",
)
"""The scalars of one walk, in the order of ``walk_loop.c``'s ``S_*`` offsets (see :meth:`WalkLoop.walk`).
``start_resistance`` [ohm]: the knee's actuator state at the start is the first voltage over it (1 for the damper,
whose filtered voltage u starts at the voltage; the coil's resistance for the rotary knee, whose current starts at
the voltage's steady current), as :func:`~prosthesis_sym.simulate.walk.simulation.initial_state` computes it.
``stalled`` [s]: the walk ends when this long has passed since the last heel strike
(:data:`~prosthesis_sym.simulate.walk.simulation.STALLED` wearer strides)."""

PRECISIONS = ("double", "float")
"""The phase-aware controller's arithmetic: the C compiled with ``PSYM_WALK_DOUBLE``, or the device's float."""
KIND_PHASE_AWARE, KIND_CONSTANT = 0, 1
MODE_PLAIN, MODE_RECORD, MODE_RESUME = 0, 1, 2
LOOP_FLAGS = ("-O3", "-fno-math-errno", "-fno-semantic-interposition")
"""The loop's compiler flags (beside the project's strict ``-std=c99``, which contracts no multiply-add): -O3
changes no floating-point result, only the speed (about 15 % over -O2, measured on the RK4);
``-fno-semantic-interposition`` lets the compiler inline the generated model's helpers (``psym_sq``, exported
from the shared library and otherwise called through its PLT), the same arithmetic."""
_NU = 7


@dataclass(frozen=True)
class WalkLoopResult:
    """The arrays of one walk, cut to the samples walked (as :class:`~prosthesis_sym.simulate.walk.WalkRun` holds them).

    Attributes
    ----------
    states, outputs, inputs : ndarray, shape (n, nx), (n, ny), (n, 7)
    command, voltage : ndarray, shape (n,)
    gait : ndarray of int, shape (n,)
    quad : ndarray, shape (n, 2)
        ``W`` and ``R`` [J] (zeros for the rigid model).
    heel_strikes, toe_offs : tuple of float [s]
    fell : bool
    snapshot : ndarray or None
        The loop's state at the fault's heel strike (``MODE_RECORD``), None when the walk never reached it.
    """

    states: np.ndarray
    outputs: np.ndarray
    inputs: np.ndarray
    command: np.ndarray
    voltage: np.ndarray
    gait: np.ndarray
    quad: np.ndarray
    heel_strikes: tuple[float, ...]
    toe_offs: tuple[float, ...]
    fell: bool
    snapshot: np.ndarray | None


class WalkLoop:
    """The compiled loop for one knee model (``walk_mr_*`` or ``walk_rotary_*``) and controller precision.

    Parameters
    ----------
    series : WearerSeries
        The sizes of the wearer's series (as for :class:`~.walking.WalkStepper`).
    precision : {"double", "float"}
    flags : tuple of str
    actuator : {"damper", "rotary"}
        The knee: the paper's damper or the rotary MR knee (both driven by the coil voltage).
    """

    def __init__(
        self,
        series: WearerSeries,
        precision: str = "double",
        flags: tuple[str, ...] = LOOP_FLAGS,
        actuator: str = "damper",
    ):
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
        if actuator not in ("damper", "rotary"):
            raise ValueError(f"the C loop drives a voltage knee (damper or rotary), got {actuator!r}")
        model = WALK_TAGS[actuator]
        lib = ctypes.CDLL(str(compiled_library()))
        rates, outputs = (signature(lib, f"walk_{model}_{n}") for n in ("rates", "outputs"))
        states = layout.walk_actuator_state(actuator)
        if rates.in_sizes[0] != states.size or outputs.out_sizes[0] != layout.WALK_OUTPUTS.size:
            raise ValueError(f"walk_{model}_rates does not have the layout's sizes")
        self.nx, self.ny, self.nq = states.size, outputs.out_sizes[0], rates.out_sizes[1]
        self.np = rates.in_sizes[3]
        source = generated_source()
        controller = verified_file("c/walk_controller.c")
        header = verified_file("c/walk_controller.h")
        sigs = (rates, outputs)
        tag = f"walkloop_{precision}" if actuator == "damper" else f"walkloop_{model}_{precision}"
        rk4 = render(
            WALK_TEMPLATES,
            "walk_rk4.c",
            source=source,
            rates=rates.name,
            outputs=outputs.name,
            tag=f"{tag}_rk4",
            nx=self.nx,
            nq=self.nq,
            ny=self.ny,
            thigh_harmonics=series.thigh_harmonics,
            path_harmonics=series.path_harmonics,
            spline_knots=series.spline_knots,
            sz_arg=max(max(s.sz_arg for s in sigs), 4),
            sz_res=max(max(s.sz_res for s in sigs), 1),
            sz_iw=max(max(s.sz_iw for s in sigs), 1),
            sz_w=max(max(s.sz_w for s in sigs), 1),
            **{f"i_{n}": states.index(n) for n in ("hip_x", "hip_vx", "hip_y", "hip_vy", "theta1", "omega1")},
        )
        Y = layout.WALK_OUTPUTS
        loop = render(
            WALK_TEMPLATES,
            "walk_loop.c",
            substeps_name="substeps",
            double_controller=int(precision == "double"),
            controller=controller,
            nsetup=len(SETUP_FIELDS),
            setup_offsets="\n".join(f"#define S_{f.upper()} {i}" for i, f in enumerate(SETUP_FIELDS)),
            ncfg=len(CONFIG_FIELDS),
            config_fields="\n".join(f"  cfg->{f} = (psym_walk_real)c[{i}];" for i, f in enumerate(CONFIG_FIELDS)),
            i_u=states.index("u" if actuator == "damper" else "coil_current"),
            i_phi=Y.index("phi"),
            i_rate=Y.index("phidot"),
            i_load=Y.index("axial_load"),
            i_grf=Y.index("grf_y"),
            tag=tag,
            advance=f"{tag}_rk4_advance",
        )
        path = compile_driver(tag, rk4 + "\n" + loop, flags, depends=(source, controller, header))
        self._lib = ctypes.CDLL(str(path))
        sizes = {n: getattr(self._lib, f"{tag}_{n}") for n in ("snapshot_size", "setup_size", "config_size")}
        sizes["wearer_size"] = getattr(self._lib, f"{tag}_rk4_wearer_size")
        for fn in sizes.values():
            fn.restype = ctypes.c_int
        if sizes["wearer_size"]() != series.size or sizes["setup_size"]() != len(SETUP_FIELDS):
            raise ValueError("the loop's layout differs from walk_loop.py's")
        if sizes["config_size"]() != len(CONFIG_FIELDS):
            raise ValueError("the loop's controller configuration differs from CONFIG_FIELDS")
        self.snapshot_size = sizes["snapshot_size"]()
        fn = getattr(self._lib, f"{tag}_walk")
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p] * 5 + [ctypes.c_longlong] + [ctypes.c_void_p] * 11
        self._fn = fn
        self.series, self.precision, self.actuator = series, precision, actuator

    def walk(
        self,
        setup: dict[str, float],
        p: np.ndarray,
        wearer: np.ndarray,
        x0: np.ndarray,
        config: np.ndarray,
        mode: int = MODE_PLAIN,
        snapshot: np.ndarray | None = None,
        prefix: WalkLoopResult | None = None,
    ) -> WalkLoopResult:
        """One walk (``walk_loop.c``'s ``_walk``).

        Parameters
        ----------
        setup : dict
            :data:`SETUP_FIELDS` by name.
        p, wearer, x0, config : ndarray
            The walk parameters, the wearer's array, the state at the first heel strike, the controller's
            configuration (:data:`~prosthesis_sym.control.walk.CONFIG_FIELDS`).
        mode : int
            :data:`MODE_PLAIN`, :data:`MODE_RECORD` (keep the snapshot at heel strike ``fault_stride``) or
            :data:`MODE_RESUME` (from ``snapshot`` on, with the fault; ``prefix`` is the recorded walk).

        Raises
        ------
        RuntimeError
            A generated function failed, or the event arrays filled up.
        """
        n_max, strides = int(setup["n_max"]), int(setup["strides"])
        values = np.array([float(setup[f]) for f in SETUP_FIELDS])
        states, outputs = np.zeros((n_max, self.nx)), np.zeros((n_max, self.ny))
        inputs, quad = np.zeros((n_max, _NU)), np.zeros((n_max, 2))
        command, voltage = np.zeros(n_max), np.zeros(n_max)
        gait = np.zeros(n_max, dtype=np.int64)
        strikes, toes = np.zeros(strides + 2), np.zeros(strides + 2)
        counts = np.zeros(5, dtype=np.int64)
        snap = np.zeros(self.snapshot_size) if snapshot is None else np.array(snapshot, dtype=float)
        if mode == MODE_RESUME:
            if snapshot is None or prefix is None:
                raise ValueError("resuming needs the snapshot and the recorded walk")
            k = int(snap[-1])
            if k >= n_max:
                raise ValueError(f"the snapshot's sample {k} lies beyond this walk's {n_max} samples")
            for mine, theirs in (
                (states, prefix.states),
                (outputs, prefix.outputs),
                (inputs, prefix.inputs),
                (quad, prefix.quad),
                (command, prefix.command),
                (voltage, prefix.voltage),
                (gait, prefix.gait),
            ):
                mine[:k] = theirs[:k]
            n_strikes, n_toes = int(snap[-3]), int(snap[-2])
            strikes[:n_strikes] = prefix.heel_strikes[:n_strikes]
            toes[:n_toes] = prefix.toe_offs[:n_toes]
        arrays = (values, p, wearer, x0, config)
        buffers = [np.ascontiguousarray(a, dtype=float) for a in arrays]
        code = self._fn(
            *(b.ctypes.data for b in buffers),
            mode,
            snap.ctypes.data,
            states.ctypes.data,
            outputs.ctypes.data,
            inputs.ctypes.data,
            command.ctypes.data,
            voltage.ctypes.data,
            gait.ctypes.data,
            quad.ctypes.data,
            strikes.ctypes.data,
            toes.ctypes.data,
            counts.ctypes.data,
        )
        if code == 3:
            raise RuntimeError("the walk's event arrays are full (more heel strikes or toe-offs than strides)")
        if code:
            raise RuntimeError("a generated walking function returned an error")
        n = int(counts[0])
        return WalkLoopResult(
            states=states[:n],
            outputs=outputs[:n],
            inputs=inputs[:n],
            command=command[:n],
            voltage=voltage[:n],
            gait=gait[:n],
            quad=quad[:n],
            heel_strikes=tuple(float(t) for t in strikes[: int(counts[1])]),
            toe_offs=tuple(float(t) for t in toes[: int(counts[2])]),
            fell=bool(counts[3]),
            snapshot=snap if mode == MODE_RECORD and counts[4] else None,
        )
