"""The walk of :func:`~prosthesis_sym.simulate.walk.simulate_walk`, its whole sampled loop in C.

:func:`simulate_walk_c` is :func:`~prosthesis_sym.simulate.walk.simulate_walk`
for the controllers a population needs (:data:`C_CONTROLLERS`: the phase-aware
``semi-active`` knee as the generated C ``psym_walk_step``, and the passive
``passive-0`` and ``passive-max``), run by one C call
(:class:`~prosthesis_sym.simulate.walk.c_driver.WalkLoop`) instead of a
Python loop over the 1 ms samples: the same initial state, the same wearer,
the same events and fault, the same record, so the :class:`WalkRun` is the
same, with the subject's knee (the paper's damper, or the rotary MR knee when
``params.rotary_knee`` is set: :func:`~.simulation.knee_model`). ``simulate_walk`` stays the reference: with the Python controller of the
same precision (``walk_controller_step``, double or ``single``) the two walks
are equal to the bit (``tests/simulate/test_walk_c_loop.py``), as long as NumPy's float64
``cos`` and ``sin`` are the C library's (the heel strike's path offset is
evaluated by both; they are on x86-64 without AVX-512, where NumPy calls libm).

:func:`walk_and_fault` adds the walk with a sensor fault at a point of stride
``fault_stride`` without walking its first strides twice: until that stride's
heel strike the faulted walk is the walk without the fault, so the loop keeps
its state there (a snapshot) and the faulted walk resumes from it. Equal to
the bit to ``simulate_walk(..., fault_at=..., strides=fault_strides)``.
:func:`record_walk` and :func:`walk_further` use the same snapshot without a
fault: a walk kept at the heel strike that ended it and walked on to more
strides (a fitting session's candidates, ``design/walk_fitting.py``).

No SymPy.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from ... import validate
from ...control.walk import WALK_SAMPLE_TIME, WalkControllerConfig, walk_config_values
from ...errors import InputError, ParameterError
from ...parameters import ParameterSet
from .c_driver import (
    KIND_CONSTANT,
    KIND_PHASE_AWARE,
    MODE_PLAIN,
    MODE_RECORD,
    MODE_RESUME,
    WalkLoop,
    WalkLoopResult,
)
from .reference import HARMONICS, PATH_HARMONICS, WalkingReference, walking_reference
from .simulation import (
    CONTACT_OFF,
    CONTACT_ON,
    FALLEN,
    FIRST_STEADY_STRIDE,
    LOADED,
    RK4_SUBSTEPS,
    STALLED,
    WalkRun,
    Wearer,
    check_fault_at,
    check_strides,
    coil_resistance,
    initial_state,
    knee_controller_config,
    knee_model,
    knee_voltage_max,
    walk_model_vector,
    walk_samples,
    wearer_array,
)
from .stepper import WearerSeries

__all__ = [
    "C_CONTROLLERS",
    "simulate_walk_c",
    "walk_and_fault",
    "FaultBranch",
    "walk_and_faults",
    "FaultWalk",
    "WalkRecord",
    "record_walk",
    "walk_further",
]

C_CONTROLLERS = ("semi-active", "passive-0", "passive-max")
"""The controllers the C loop runs (the names of :data:`~prosthesis_sym.simulate.walk.WALK_CONTROLLERS`)."""


@functools.lru_cache(maxsize=4)
def _loop(knots: int, precision: str, actuator: str = "damper") -> WalkLoop:
    return WalkLoop(WearerSeries(HARMONICS, PATH_HARMONICS, knots), precision, actuator=actuator)


@dataclass(frozen=True)
class _Walk:
    """What one subject's walks share: the reference, the wearer's array, the start, the parameters."""

    params: ParameterSet
    actuator: str
    wearer: Wearer
    reference: WalkingReference
    weight: float
    hip_height: float
    x0: np.ndarray
    p: np.ndarray
    wearer_array: np.ndarray
    config: WalkControllerConfig
    Ts: float
    substeps: int

    def setup(self, controller: str, strides: int, fault_at: float | None, fault_stride: int) -> dict[str, float]:
        """``SETUP_FIELDS`` of one walk of ``strides`` strides (``n_max`` as :func:`simulate_walk`'s)."""
        kind, volts = KIND_PHASE_AWARE, 0.0
        if controller == "passive-0":
            kind = KIND_CONSTANT
        elif controller == "passive-max":
            kind, volts = KIND_CONSTANT, knee_voltage_max(self.params)
        ref = self.reference
        return {
            "Ts": self.Ts,
            "h": self.Ts / self.substeps,
            "substeps": self.substeps,
            "n_max": walk_samples(strides, ref.stride_time, self.Ts),
            "strides": strides,
            "weight": self.weight,
            "hip_height": self.hip_height,
            "fallen": FALLEN,
            "loaded": LOADED,
            "contact_off": CONTACT_OFF,
            "contact_on": CONTACT_ON,
            "stride_time": ref.stride_time,
            "speed": ref.speed,
            "omega": ref.omega,
            "kind": kind,
            "voltage": volts,
            "fault_stride": fault_stride,
            "fault_at": math.nan if fault_at is None else fault_at,
            "start_resistance": coil_resistance(self.params) if self.actuator == "rotary" else 1.0,
            "stalled": STALLED * ref.stride_time,
        }

    def run(self, controller: str, result: WalkLoopResult, fault_time: float | None = None) -> WalkRun:
        n = result.command.size
        return WalkRun(
            controller=controller,
            actuator=self.actuator,
            Ts=float(self.Ts),
            time=np.arange(n) * self.Ts,
            state=result.states,
            outputs=result.outputs,
            hip_torque=result.inputs[:, 0],
            other_leg=result.inputs[:, 5:7],
            support=result.inputs[:, 3:5],
            command=result.command,
            voltage=result.voltage,
            gait_state=result.gait,
            work=result.quad[:, 0],
            alpha_term=result.quad[:, 1],
            heel_strikes=result.heel_strikes,
            toe_offs=result.toe_offs,
            fell=result.fell,
            body_weight=self.weight,
            reference=self.reference,
            params=self.params,
            wearer=self.wearer,
            fault_time=fault_time,
        )


def _prepare(
    params: ParameterSet,
    cadence: float,
    wearer: Wearer | None,
    config: WalkControllerConfig | None,
    Ts: float,
    substeps: int,
) -> _Walk:
    """:func:`simulate_walk`'s prelude: the reference, the start (its coil voltage set in C), the wearer."""
    wearer = wearer or Wearer()
    actuator = knee_model(params, "damper")
    p = walk_model_vector(params, actuator)  # a walking subject, or a ParameterError naming what is missing
    body = params.walk
    if body is None:  # walk_vector refuses it first; this tells the type checker
        raise ParameterError(f"{params.source}: not a walking subject (no walk parameters)")
    reference = walking_reference(params.leg.l[0], params.leg.l[1], cadence)
    weight = body.body_mass * params.leg.g
    x0, hip_height = initial_state(params, reference, actuator, 0.0)
    config = config or knee_controller_config(params)
    return _Walk(
        params=params,
        actuator=actuator,
        wearer=wearer,
        reference=reference,
        weight=weight,
        hip_height=hip_height,
        x0=x0,
        p=np.asarray(p, dtype=float),
        wearer_array=wearer_array(params, reference, wearer, hip_height, weight),
        config=config,
        Ts=float(Ts),
        substeps=validate.integer("substeps", substeps, minimum=1),
    )


def _config_array(config: WalkControllerConfig) -> np.ndarray:
    return np.array(list(walk_config_values(config).values()), dtype=float)


def _check_controller(controller: str) -> str:
    return validate.one_of("controller", controller, C_CONTROLLERS)


def _fault_time(result: WalkLoopResult, fault_at: float, fault_stride: int) -> float | None:
    strikes = result.heel_strikes
    if len(strikes) <= fault_stride:
        return None
    t = strikes[fault_stride]
    return t + fault_at / 100.0 * (t - strikes[fault_stride - 1])


def simulate_walk_c(
    params: ParameterSet,
    controller: str,
    strides: int = 10,
    cadence: float = 1.0,
    wearer: Wearer | None = None,
    Ts: float = WALK_SAMPLE_TIME,
    config: WalkControllerConfig | None = None,
    substeps: int = RK4_SUBSTEPS,
    fault_at: float | None = None,
    fault_stride: int = FIRST_STEADY_STRIDE,
    precision: str = "double",
) -> WalkRun:
    """:func:`~prosthesis_sym.simulate.walk.simulate_walk` of one of :data:`C_CONTROLLERS`, its loop in C.

    The parameters are ``simulate_walk``'s, and ``precision`` (``"double"``, or ``"float"`` as the device
    runs it) is the arithmetic of the phase-aware controller's C.
    """
    controller = _check_controller(controller)
    strides = check_strides(strides)
    walk = _prepare(params, cadence, wearer, config, Ts, substeps)
    if fault_at is not None:
        fault_at = check_fault_at(fault_at)
        fault_stride = validate.integer("fault stride", fault_stride, minimum=1, maximum=strides - 1, error=InputError)
    loop = _loop(walk.reference.other_leg_x.knots, precision, walk.actuator)
    setup = walk.setup(controller, strides, fault_at, fault_stride)
    result = loop.walk(setup, walk.p, walk.wearer_array, walk.x0, _config_array(walk.config), MODE_PLAIN)
    fault_time = _fault_time(result, fault_at, fault_stride) if fault_at is not None else None
    return walk.run(controller, result, fault_time)


@dataclass(frozen=True)
class FaultBranch:
    """The phase-aware knee's walk and the same walk with a sensor fault (:func:`walk_and_fault`).

    Attributes
    ----------
    walk : WalkRun
        ``strides`` strides without a fault.
    fault : WalkRun
        ``fault_strides`` strides with the fault at ``fault_at`` % of stride ``fault_stride``.
    resumed : bool
        The faulted walk was resumed from the walk's state at the fault's heel strike (False: walked from the
        start, because the walk never reached that heel strike within the faulted walk's samples).
    """

    walk: WalkRun
    fault: WalkRun
    resumed: bool


def walk_and_fault(
    params: ParameterSet,
    strides: int = 10,
    fault_at: float = 0.0,
    fault_stride: int = FIRST_STEADY_STRIDE,
    fault_strides: int | None = None,
    cadence: float = 1.0,
    wearer: Wearer | None = None,
    config: WalkControllerConfig | None = None,
    precision: str = "double",
    Ts: float = WALK_SAMPLE_TIME,
    substeps: int = RK4_SUBSTEPS,
) -> FaultBranch:
    """The ``semi-active`` walk of ``strides`` strides, and the walk of ``fault_strides`` strides (default
    ``fault_stride + 1``: to the heel strike after the faulted stride) with the sensor fault at ``fault_at`` % of
    stride ``fault_stride``, the faulted walk resumed from the first at that stride's heel strike.

    Each equals :func:`simulate_walk_c` (and ``simulate_walk``) with the same arguments, to the bit.
    """
    walk, faults = walk_and_faults(
        params,
        ((fault_at, None),),
        strides,
        fault_stride,
        fault_strides,
        cadence,
        wearer,
        config,
        precision,
        Ts,
        substeps,
    )
    return FaultBranch(walk, faults[0].fault, faults[0].resumed)


@dataclass(frozen=True)
class FaultWalk:
    """One faulted walk of :func:`walk_and_faults`.

    Attributes
    ----------
    fault_at : float [%]
        The fault's point in stride ``fault_stride``.
    safe_voltage : float [V]
        What the controller held from the fault on (its configured safe voltage).
    fault : WalkRun
    resumed : bool
        Resumed from the walk without the fault at the faulted stride's heel strike (False: walked from the start).
    """

    fault_at: float
    safe_voltage: float
    fault: WalkRun
    resumed: bool


def walk_and_faults(
    params: ParameterSet,
    faults: tuple[tuple[float, float | None], ...],
    strides: int = 10,
    fault_stride: int = FIRST_STEADY_STRIDE,
    fault_strides: int | None = None,
    cadence: float = 1.0,
    wearer: Wearer | None = None,
    config: WalkControllerConfig | None = None,
    precision: str = "double",
    Ts: float = WALK_SAMPLE_TIME,
    substeps: int = RK4_SUBSTEPS,
) -> tuple[WalkRun, tuple[FaultWalk, ...]]:
    """The ``semi-active`` walk of ``strides`` strides once, and from its state at the heel strike of stride
    ``fault_stride`` one faulted walk of ``fault_strides`` strides (default ``fault_stride + 1``) per entry
    ``(fault_at [%], safe_voltage [V] or None: the configuration's)`` of ``faults``.

    The faulted walks share the walk's configuration but for the safe voltage, which acts only once the
    controller has latched a fault, so until the faulted stride's heel strike each is the walk without the
    fault (as long as the controller has not latched a fault of its own before it, as a walking controller on a
    valid configuration and plausible readings does not). A safe voltage of 0 is a loss of power: the sensor
    fault latches the controller at the fault's first sample, and from then on the coil is driven with no
    voltage, whatever the controller's state. Each faulted walk equals :func:`simulate_walk_c` (and
    ``simulate_walk``) with its configuration and ``fault_at``, to the bit.
    """
    strides = check_strides(strides)
    fault_strides = check_strides(fault_stride + 1 if fault_strides is None else fault_strides)
    fault_stride = validate.integer(
        "fault stride", fault_stride, minimum=1, maximum=min(strides, fault_strides) - 1, error=InputError
    )
    walk = _prepare(params, cadence, wearer, config, Ts, substeps)
    loop = _loop(walk.reference.other_leg_x.knots, precision, walk.actuator)
    main = loop.walk(
        walk.setup("semi-active", strides, None, fault_stride),
        walk.p,
        walk.wearer_array,
        walk.x0,
        _config_array(walk.config),
        MODE_RECORD,
    )
    out = []
    for fault_at, safe in faults:
        fault_at = check_fault_at(fault_at)
        config = walk.config if safe is None else dataclasses.replace(walk.config, safe_voltage=float(safe))
        cfg = _config_array(config)
        setup = walk.setup("semi-active", fault_strides, fault_at, fault_stride)
        snapshot = main.snapshot
        if snapshot is not None and int(snapshot[-1]) < setup["n_max"]:
            faulted = loop.walk(setup, walk.p, walk.wearer_array, walk.x0, cfg, MODE_RESUME, snapshot, main)
            resumed = True
        else:
            faulted = loop.walk(setup, walk.p, walk.wearer_array, walk.x0, cfg, MODE_PLAIN)
            resumed = False
        run = walk.run("semi-active", faulted, _fault_time(faulted, fault_at, fault_stride))
        out.append(FaultWalk(fault_at, float(config.safe_voltage), run, resumed))
    return walk.run("semi-active", main), tuple(out)


@dataclass(frozen=True)
class WalkRecord:
    """A phase-aware walk kept at the heel strike that ended it, to walk on from there (:func:`record_walk`,
    :func:`walk_further`)."""

    walk: _Walk
    loop: WalkLoop
    result: WalkLoopResult
    precision: str

    @property
    def reached(self) -> bool:
        """The walk ended at its last heel strike (not by a fall, a stop or its cap of samples)."""
        return self.result.snapshot is not None


def record_walk(
    params: ParameterSet,
    strides: int,
    config: WalkControllerConfig | None = None,
    precision: str = "double",
    cadence: float = 1.0,
    wearer: Wearer | None = None,
    Ts: float = WALK_SAMPLE_TIME,
    substeps: int = RK4_SUBSTEPS,
) -> tuple[WalkRun, WalkRecord]:
    """The ``semi-active`` walk of :func:`simulate_walk_c` (the same to the bit), with the loop's state kept at the
    heel strike that ends it, so that :func:`walk_further` walks it on without walking its strides again."""
    strides = check_strides(strides)
    walk = _prepare(params, cadence, wearer, config, Ts, substeps)
    loop = _loop(walk.reference.other_leg_x.knots, precision, walk.actuator)
    setup = walk.setup("semi-active", strides, None, strides)  # the snapshot at heel strike strides + 1: the end
    result = loop.walk(setup, walk.p, walk.wearer_array, walk.x0, _config_array(walk.config), MODE_RECORD)
    return walk.run("semi-active", result), WalkRecord(walk, loop, result, precision)


def walk_further(record: WalkRecord, strides: int) -> WalkRun:
    """The recorded walk walked on to ``strides`` strides: :func:`simulate_walk_c`'s walk of ``strides`` strides on
    the same settings, to the bit, its first strides not walked again (walked afresh when the record did not end at
    a heel strike: :attr:`WalkRecord.reached`).

    Raises
    ------
    InputError
        ``strides`` not more than the recorded walk's.
    """
    strides = check_strides(strides)
    walk = record.walk
    recorded = len(record.result.heel_strikes) - 1
    if strides <= recorded:
        raise InputError(f"a walk of {recorded} strides walks on to more strides, not {strides}")
    setup = walk.setup("semi-active", strides, None, recorded)
    cfg = _config_array(walk.config)
    snapshot: np.ndarray | None = record.result.snapshot
    prefix: WalkLoopResult | None = record.result
    mode = MODE_RESUME
    if snapshot is None or int(snapshot[-1]) >= setup["n_max"]:
        mode, snapshot, prefix = MODE_PLAIN, None, None
    result = record.loop.walk(setup, walk.p, walk.wearer_array, walk.x0, cfg, mode, snapshot, prefix)
    return walk.run("semi-active", result)
