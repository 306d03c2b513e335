"""The loaded leg's RK4 over one sampling period, in C, with the wearer evaluated in C (``templates/walk_rk4.c``).

The generated ``walk_mr_rates`` (the ODE and the knee's power terms in one function; ``walk_torque_rates``,
``walk_rotary_rates``) takes the wearer's inputs ``u = (tau_hip, force_x, force_y)``; they depend on time and on the
state (a PD of the hip, a PD of the body's path, the other leg's force), so
the driver evaluates them at every RK4 stage from a flat array of the wearer's
settings (:data:`WEARER_FIELDS`, then the series). One ctypes call advances one
sample and returns the outputs the controller senses next.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from ...model import layout
from ...runtime.fastcall.driver import compile_template, compiled_library, generated_source, signature

WALK_TEMPLATES = "prosthesis_sym.simulate.walk"
"""The package whose ``templates/`` folder holds the walk's C drivers (``walk_rk4.c``, ``walk_loop.c``)."""

__all__ = ["WalkStepper", "WEARER_FIELDS", "WearerSeries", "WALK_TAGS"]

WALK_TAGS = {"damper": "mr", "torque": "torque", "rotary": "rotary"}
"""The generated functions of each loaded-leg model: ``walk_<tag>_ode``, ``_outputs``, (but for the torque
actuator) ``_power``, and ``_rates``, the ODE and the power in one function, which the RK4 drivers call."""

WEARER_FIELDS = (
    "omega",
    "hip_stiffness",
    "hip_damping",
    "support_kx",
    "support_dx",
    "support_ky",
    "support_dy",
    "speed",
    "x0",
    "y0",
    "weight",
    "t0",
)
"""The scalar head of the wearer's array, in the order of ``walk_rk4.c``'s ``W_*`` offsets."""


@dataclass(frozen=True)
class WearerSeries:
    """The sizes of the wearer's series: thigh and path harmonics, spline knots."""

    thigh_harmonics: int
    path_harmonics: int
    spline_knots: int

    @property
    def size(self) -> int:
        return (
            len(WEARER_FIELDS)
            + 2 * self.thigh_harmonics
            + 1
            + 2 * (2 * self.path_harmonics + 1)
            + 2 * 4 * self.spline_knots
        )


class WalkStepper:
    """Classical RK4 of the loaded leg over a sample with the knee's command held, the wearer in C.

    Parameters
    ----------
    actuator : {"damper", "torque", "rotary"}
        ``walk_mr_*`` (with the damper's work and alpha term as quadratures), ``walk_torque_*`` or
        ``walk_rotary_*`` (with the brake's work and a zero alpha term as quadratures).
    series : WearerSeries
    flags : tuple of str

    Attributes
    ----------
    state : ndarray
        ``(x, W, R)`` for the damper and the rotary knee, ``x`` for the torque actuator; advanced in place.
    held, p, wearer : ndarray
        Input buffers: the knee's command, the walk parameters, the wearer's array.
    y : ndarray
        The outputs (:data:`~prosthesis_sym.model.layout.WALK_OUTPUTS`) at the end of the last advance.
    u : ndarray
        ``(tau_hip, force_x, force_y, support_x, support_y, other_x, other_y)`` there [N m, N, ...].
    """

    def __init__(self, actuator: str, series: WearerSeries, flags: tuple[str, ...] = ("-O2", "-fno-math-errno")):
        tag = WALK_TAGS[actuator]
        lib = ctypes.CDLL(str(compiled_library()))
        rates = signature(lib, f"walk_{tag}_rates")
        outputs = signature(lib, f"walk_{tag}_outputs")
        sigs = [rates, outputs]
        nq = rates.out_sizes[1] if actuator != "torque" else 0
        states = layout.walk_actuator_state(actuator)
        if rates.in_sizes[0] != states.size or outputs.out_sizes[0] != layout.WALK_OUTPUTS.size:
            raise ValueError(f"walk_{tag}_rates does not have the layout's sizes")
        self.nx, self.nq = states.size, nq
        index = {f"i_{n}": states.index(n) for n in ("hip_x", "hip_vx", "hip_y", "hip_vy", "theta1", "omega1")}
        source = generated_source()
        name = f"walk_{tag}_rk4"
        path = compile_template(
            f"walkrk4_{tag}",
            "walk_rk4.c",
            package=WALK_TEMPLATES,
            flags=flags,
            depends=source,
            source=source,
            rates=rates.name,
            outputs=outputs.name,
            tag=name,
            nx=self.nx,
            nq=nq,
            ny=outputs.out_sizes[0],
            thigh_harmonics=series.thigh_harmonics,
            path_harmonics=series.path_harmonics,
            spline_knots=series.spline_knots,
            sz_arg=max(max(s.sz_arg for s in sigs), 4),
            sz_res=max(max(s.sz_res for s in sigs), 1),
            sz_iw=max(max(s.sz_iw for s in sigs), 1),
            sz_w=max(max(s.sz_w for s in sigs), 1),
            **index,
        )
        self._lib = ctypes.CDLL(str(path))
        size = getattr(self._lib, f"{name}_wearer_size")
        size.restype = ctypes.c_int
        if size() != series.size:
            raise ValueError(f"the wearer's array has {series.size} entries, the driver expects {size()}")
        fn = getattr(self._lib, f"{name}_advance")
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_longlong, ctypes.c_double, ctypes.c_double] + [ctypes.c_void_p] * 6
        self._fn = fn
        self.series = series
        self.state = np.zeros(self.nx + self.nq)
        self.held = np.zeros(1)
        self.p = np.zeros(rates.in_sizes[3])
        self.wearer = np.zeros(series.size)
        self.y = np.zeros(outputs.out_sizes[0])
        self.u = np.zeros(7)
        self._ptrs = tuple(a.ctypes.data for a in (self.state, self.held, self.p, self.wearer, self.y, self.u))

    def advance(self, steps: int, h: float, t0: float) -> np.ndarray:
        """``steps`` RK4 steps of ``h`` [s] from ``t0`` [s] (in place); :attr:`y` and :attr:`u` at the end.

        ``steps = 0`` evaluates :attr:`y` and :attr:`u` at ``t0`` without moving.

        Raises
        ------
        FloatingPointError
            The state is no longer finite (the step diverged).
        """
        code = self._fn(steps, h, t0, *self._ptrs)
        if code == 2:
            raise FloatingPointError(f"the loaded leg's RK4 state is not finite after the step from t = {t0:.6g} s")
        if code:
            raise RuntimeError("a generated walking function returned an error")
        return self.state
