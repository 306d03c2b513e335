"""The walk's faults by fault point and failure mode: what the stance after a fault does (``simulate walk --faults``).

Three failure modes of the semi-active knee (:data:`FAULT_MODES`), each injected
at every point of :data:`FAULT_POINTS` of stride
:data:`~.simulation.FIRST_STEADY_STRIDE` (on the limit cycle):

- ``safe-state``: the controller detects the fault (the knee encoder reads NaN
  from the fault on, as a broken wire would), latches it and holds its
  configured ``safe_voltage`` (the subject's default, what
  :func:`safe_voltage_rule` picks, or a parameter file's
  ``[controller] safe_voltage``);
- ``power-loss``: the knee loses its power: no coil current whatever the code
  does. The voltage is 0 from the fault on, and the knee's actuator follows its
  own dynamics there: the rotary knee's coil current decays with its L/R, the
  paper's damper's filtered voltage with its first-order lag. In the loop it is
  the same sensor fault with a safe voltage of 0 (the controller latches at the
  fault's first sample, so the voltage is 0 from that sample on, whatever state
  the controller was in); :class:`PowerLoss` is the same failure as a controller
  that wraps any other, for :func:`~.simulation.simulate_walk`, and the two are
  equal to the bit (``tests/simulate/test_walk_faults.py``);
- ``high-resistance``: the sensor fault with v_max as the safe voltage, the
  safe state of a C-Leg-like knee (high flexion damping on a critical error),
  whatever the configured one: what the rule weighed against the default.

For each, at the subject's hip and at the weak hip
(:data:`~.simulation.WEAK_HIP_STIFFNESS`), :func:`fault_table` reports the knee
flexion under the weight after the fault (:func:`~.simulation.stance_after`:
the rest of the faulted stance and the next one) and its verdict
(:data:`VERDICTS`). The walks run in C (:func:`~.c_loop.walk_and_faults`: one
walk to the faulted stride's heel strike, each faulted walk resumed from it).

No SymPy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ... import validate
from ...control.walk import WALK_SAMPLE_TIME, WalkControllerConfig
from ...errors import InputError
from ...parameters import ParameterSet
from .c_loop import walk_and_faults
from .simulation import (
    BUCKLE_DEG,
    FIRST_STEADY_STRIDE,
    SAFE_STANCE_KNEE,
    STANCE_WINDOW,
    WEAK_HIP_STIFFNESS,
    WalkCommand,
    WalkController,
    WalkRun,
    Wearer,
    knee_controller_config,
    stance_after,
)

__all__ = [
    "FAULT_POINTS",
    "MID_STANCE_PCT",
    "FAULT_MODES",
    "VERDICTS",
    "FaultCase",
    "FaultTable",
    "fault_table",
    "fault_verdict",
    "PowerLoss",
    "SAFE_VOLTAGE_CANDIDATES",
    "safe_voltage_rule",
    "pick_safe_voltage",
]

MID_STANCE_PCT = 20.0
"""Mid stance [% of the stride]: the middle of Perry's mid-stance phase (10 to 30 % of the gait cycle), the knee
under the body's weight after its stance flexion."""
FAULT_POINTS: dict[str, float] = {
    "heel strike": 0.0,
    "mid stance": MID_STANCE_PCT,
    "60 %": 60.0,
    "70 %": 70.0,
    "80 %": 80.0,
    "90 %": 90.0,
}
"""Where in the stride [%] a fault begins, by name: the heel strike, mid stance, and 60 to 90 % (toe-off, the
swing's flexion, its extension, terminal swing)."""
FAULT_MODES = ("safe-state", "power-loss", "high-resistance")
"""The failure modes (see the module docstring)."""
VERDICTS = ("holds", "flexes", "buckles", "falls")
"""The verdict on the stance after a fault (:func:`fault_verdict`): the knee stays at most
:data:`~.simulation.SAFE_STANCE_KNEE`; flexes past it but not past :data:`~.simulation.BUCKLE_DEG`; buckles past
it; the body falls (or the next stance never comes)."""


def fault_verdict(peak_deg: float, fell: bool) -> str:
    """The :data:`VERDICTS` entry of a stance after a fault that peaked at ``peak_deg`` [deg]."""
    if fell or not math.isfinite(peak_deg):
        return "falls"
    if peak_deg <= SAFE_STANCE_KNEE:
        return "holds"
    return "flexes" if peak_deg <= BUCKLE_DEG else "buckles"


@dataclass(frozen=True)
class PowerLoss:
    """A loss of the knee's power under any controller: from the first sample whose knee reading is not a number
    (the fault of :func:`~.simulation.simulate_walk`'s ``fault_at``) on, 0 V, whatever ``controller`` commands
    (it goes on stepping, its output unused; the record keeps its gait state)."""

    controller: WalkController

    @property
    def name(self) -> str:
        return self.controller.name

    @property
    def actuator(self) -> str:
        return self.controller.actuator

    def start(self) -> tuple[Any, bool]:
        return self.controller.start(), False

    def step(self, state, phi, phidot, load, clock):
        inner, lost = state
        lost = lost or not math.isfinite(phi)
        inner, cmd = self.controller.step(inner, phi, phidot, load, clock)
        if lost:
            return (inner, lost), WalkCommand(0.0, 0.0, cmd.state)
        return (inner, lost), cmd


@dataclass(frozen=True)
class FaultCase:
    """One faulted walk of the table.

    Attributes
    ----------
    hip_stiffness : float [N m/rad]
    point : str
        A key of :data:`FAULT_POINTS`.
    fault_at : float [% of the stride]
    mode : str
        One of :data:`FAULT_MODES`.
    voltage : float [V]
        The voltage held from the fault on.
    stance_peak_deg : float [deg]
        The knee's peak flexion under the weight after the fault (:func:`~.simulation.stance_after`; NaN when the
        walk fell before any).
    fell : bool
        The body fell, or the next stance never came.
    verdict : str
        :func:`fault_verdict`.
    """

    hip_stiffness: float
    point: str
    fault_at: float
    mode: str
    voltage: float
    stance_peak_deg: float
    fell: bool
    verdict: str

    def as_dict(self) -> dict:
        out = dict(self.__dict__)
        if not math.isfinite(self.stance_peak_deg):
            out["stance_peak_deg"] = None
        return out


@dataclass(frozen=True)
class FaultTable:
    """:func:`fault_table`'s result.

    Attributes
    ----------
    safe_voltage : float [V]
        The configured safe state's voltage.
    voltage_max : float [V]
        The knee's largest voltage (the configuration's ``v_max``).
    fault_stride : int
        The faulted stride (counted from 0).
    unfaulted_peaks : dict of float -> float
        Hip stiffness [N m/rad] -> the faulted stride's stance knee peak [deg] without a fault (the reference).
    cases : tuple of FaultCase
        By hip, then point, then mode.
    """

    safe_voltage: float
    voltage_max: float
    fault_stride: int
    unfaulted_peaks: dict[float, float]
    cases: tuple[FaultCase, ...]

    def case(self, hip_stiffness: float, point: str, mode: str) -> FaultCase:
        """The case at one hip [N m/rad], point and mode (KeyError when the table has none)."""
        for c in self.cases:
            if c.hip_stiffness == hip_stiffness and c.point == point and c.mode == mode:
                return c
        raise KeyError((hip_stiffness, point, mode))

    def as_dict(self) -> dict:
        return {
            "safe_voltage": self.safe_voltage,
            "voltage_max": self.voltage_max,
            "fault_stride": self.fault_stride,
            "unfaulted_stance_peak_deg": {
                f"{k:g}": (v if math.isfinite(v) else None) for k, v in self.unfaulted_peaks.items()
            },
            "cases": [c.as_dict() for c in self.cases],
        }


def fault_table(
    params: ParameterSet,
    wearer: Wearer | None = None,
    config: WalkControllerConfig | None = None,
    cadence: float = 1.0,
    fault_stride: int = FIRST_STEADY_STRIDE,
    precision: str = "double",
    Ts: float = WALK_SAMPLE_TIME,
) -> FaultTable:
    """Every fault point of :data:`FAULT_POINTS` in each of :data:`FAULT_MODES`, at ``wearer``'s hip and at the weak
    hip (once when ``wearer``'s is the weak one), for the semi-active knee of ``config`` (default
    :func:`~.simulation.knee_controller_config`, its safe voltage the subject's default) at ``cadence``.

    Each faulted walk runs to the heel strike two strides after the faulted stride's (``fault_stride + 2``
    strides), so that the stance after a fault late in the stride is walked too.
    """
    wearer = wearer or Wearer()
    config = config or knee_controller_config(params)
    hips = [wearer]
    if wearer.hip_stiffness != WEAK_HIP_STIFFNESS:
        hips.append(Wearer(WEAK_HIP_STIFFNESS, wearer.hip_damping_ratio, wearer.support_hz))
    volts = {"safe-state": float(config.safe_voltage), "power-loss": 0.0, "high-resistance": float(config.v_max)}
    requests = tuple((pct, volts[mode]) for pct in FAULT_POINTS.values() for mode in FAULT_MODES)
    cases, unfaulted = [], {}
    for hip in hips:
        walk, stances = _stances_after_faults(params, requests, hip, config, cadence, fault_stride, precision, Ts)
        unfaulted[hip.hip_stiffness] = _stance_peak(walk, fault_stride)
        runs = iter(stances)
        for point, pct in FAULT_POINTS.items():
            for mode in FAULT_MODES:
                peak, fell = next(runs)
                cases.append(
                    FaultCase(hip.hip_stiffness, point, pct, mode, volts[mode], peak, fell, fault_verdict(peak, fell))
                )
    return FaultTable(volts["safe-state"], float(config.v_max), fault_stride, unfaulted, tuple(cases))


def _stances_after_faults(
    params: ParameterSet,
    requests: tuple[tuple[float, float], ...],
    wearer: Wearer,
    config: WalkControllerConfig,
    cadence: float,
    fault_stride: int,
    precision: str = "double",
    Ts: float = WALK_SAMPLE_TIME,
) -> tuple[WalkRun, list[tuple[float, bool]]]:
    """The walk without a fault and, for each ``(fault_at [%], safe voltage [V])`` of ``requests``, the stance after
    that fault (:func:`~.simulation.stance_after`: peak [deg], fell), each faulted walk run to the heel strike two
    strides after the faulted stride's (so that the stance after a fault late in the stride is walked too)."""
    walk, faulted = walk_and_faults(
        params,
        requests,
        strides=fault_stride + 2,
        fault_stride=fault_stride,
        fault_strides=fault_stride + 2,
        cadence=cadence,
        wearer=wearer,
        config=config,
        precision=precision,
        Ts=Ts,
    )
    stances = [  # a walk that fell before the faulted stride has no fault time
        (math.nan, True) if branch.fault.fault_time is None else stance_after(branch.fault) for branch in faulted
    ]
    return walk, stances


def _stance_peak(run: WalkRun, stride: int) -> float:
    """The knee's peak flexion [deg] over the first :data:`~.simulation.STANCE_WINDOW` % of stride ``stride`` of
    a walk without a fault (NaN when the walk did not complete it)."""
    strikes = run.heel_strikes
    if len(strikes) <= stride + 1:
        return math.nan
    a, b = strikes[stride], strikes[stride + 1]
    inside = (run.time >= a) & (run.time <= a + STANCE_WINDOW / 100.0 * (b - a))
    return float(np.degrees(np.max(run.knee_flexion[inside])))


SAFE_VOLTAGE_CANDIDATES = 9
"""Voltages the safe-voltage rule tries, evenly spaced on [0, v_max] (:func:`safe_voltage_rule`)."""


def safe_voltage_rule(
    params: ParameterSet,
    wearer: Wearer | None = None,
    candidates: int = SAFE_VOLTAGE_CANDIDATES,
    cadence: float = 1.0,
    fault_stride: int = FIRST_STEADY_STRIDE,
) -> float:
    """The safe voltage [V] of the subject's knee: the one to hold after a fault, wherever in the stride it comes.

    Each of ``candidates`` voltages evenly spaced on [0, v_max] is held after a sensor fault at every point of
    :data:`FAULT_POINTS` of stride ``fault_stride``, at ``wearer``'s hip and at the weak hip
    (:data:`~.simulation.WEAK_HIP_STIFFNESS`), and judged by the stances after those faults
    (:func:`~.simulation.stance_after`; a fall, or a next stance that never comes, is worst of all). The rule
    returns the smallest voltage whose every stance holds (at most :data:`~.simulation.SAFE_STANCE_KNEE`), and when
    none holds everywhere, the one that holds the most stances, of those the one whose worst stance flexes least,
    and of equals the smallest (:func:`pick_safe_voltage`). Ranked by the worst stance alone, a voltage that held
    three of the twelve stances beat one that held six, its worst stance 0.014 deg shallower (the rotary knee at
    2.77 V against 0 V, both buckling to 67.8 deg with the weak hip after a fault at 60 or 70 %).

    Every fault point counts because the safe state is held through the rest of the stride: a voltage that
    holds a stance faulted at its heel strike can be held through the swing that follows, where a brake locks
    the knee flexed and the next stance lands on it (the rotary knee at every current the rule tries buckles
    after a fault at 70 %; a rule on the heel strike alone picked 0.38 V for it with the weak hip).
    """
    wearer = wearer or Wearer()
    count = validate.integer("candidates", candidates, minimum=2, error=InputError)
    config = knee_controller_config(params)
    hips = (
        [wearer]
        if wearer.hip_stiffness == WEAK_HIP_STIFFNESS
        else [
            wearer,
            Wearer(WEAK_HIP_STIFFNESS, wearer.hip_damping_ratio, wearer.support_hz),
        ]
    )
    volts = [float(v) for v in np.linspace(0.0, float(config.v_max), count)]

    def stances(tried: list[float]) -> list[list[float]]:
        """The stances after the faults [deg] at each voltage of ``tried``, every fault point at every hip (inf for
        a fall)."""
        out: list[list[float]] = [[] for _ in tried]
        for hip in hips:
            requests = tuple((pct, v) for v in tried for pct in FAULT_POINTS.values())
            _, walked = _stances_after_faults(params, requests, hip, config, cadence, fault_stride)
            for i, (peak, fell) in enumerate(walked):
                out[i // len(FAULT_POINTS)].append(math.inf if fell or not math.isfinite(peak) else peak)
        return out

    first = stances(volts[:1])  # 0 V first: when it holds everywhere nothing else need be walked
    if max(first[0]) <= SAFE_STANCE_KNEE:
        return volts[0]
    return pick_safe_voltage(volts, [*first, *stances(volts[1:])])


def pick_safe_voltage(volts: Sequence[float], stances: Sequence[Sequence[float]]) -> float:
    """The safe voltage [V] among ``volts`` (increasing) from each one's stances after the faults [deg]
    (``stances[k]``, every fault point at every hip, in the same order for every voltage; inf for a fall, and a
    stance that is not a number counts as one): the smallest whose every stance holds (at most
    :data:`~.simulation.SAFE_STANCE_KNEE`); when none does, the one holding the most stances, then the one whose
    worst stance flexes least, then the smallest.

    Raises
    ------
    ValueError
        No voltage, or not one list of stances per voltage, all of one length and none empty."""
    if len(volts) == 0 or len(volts) != len(stances) or len({len(row) for row in stances}) != 1 or not len(stances[0]):
        raise ValueError("one list of stances per voltage, all of one length and none empty, and at least one voltage")
    peaks = [[peak if math.isfinite(peak) or peak == math.inf else math.inf for peak in row] for row in stances]

    def rank(k: int) -> tuple[int, float, int]:
        held = sum(1 for peak in peaks[k] if peak <= SAFE_STANCE_KNEE)
        return (-held, max(peaks[k]), k)

    holding = [k for k in range(len(volts)) if max(peaks[k]) <= SAFE_STANCE_KNEE]
    return float(volts[holding[0]] if holding else volts[min(range(len(volts)), key=rank)])
