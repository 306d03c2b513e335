"""The walk's whole sampled loop in C (``simulate/walk/templates/walk_loop.c``) against ``simulate_walk``, the
reference: the same walk to the bit, for the generated phase-aware controller in double and in float against the
Python print of the same precision, for the passive controllers, and for the faulted walk, walked from the start
and resumed from the snapshot at the fault's heel strike.

The loop performs simulate_walk's floating-point operations in the same order (the RK4 is the same rendered
walk_rk4.c, -O3 instead of -O2 changes no result under the strict -std=c99, which contracts no multiply-add), so
no tolerance is derived: the comparison is of the bytes. A subject other than the default (1.6 m, 70 kg, a damper
off its nominal values) so that nothing the default hides passes by accident; three or four strides keep it at
seconds (the Python loop is the slow side).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from prosthesis_sym.control.walk import walk_controller_config, walk_controller_step
from prosthesis_sym.errors import InputError
from prosthesis_sym.parameters import damper_preset, walking_subject, with_knee
from prosthesis_sym.population.sampling import PERTURBED_DAMPER, perturbed_damper
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import PhaseAware, WalkRun, knee_controller_config, simulate_walk
from prosthesis_sym.simulate.walk.c_loop import record_walk, simulate_walk_c, walk_and_fault, walk_further

pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine"),
]

ARRAYS = ("time", "state", "outputs", "hip_torque", "other_leg", "support", "command", "voltage", "gait_state")
ARRAYS += ("work", "alpha_term")


@pytest.fixture(scope="module")
def subject():
    factors = (0.93, 1.05, 1.08, 0.97, 1.02, 0.95, 1.06, 0.91, 1.04, 0.98, 1.09)
    assert len(factors) == len(PERTURBED_DAMPER)
    return walking_subject(1.6, 70.0, damper=perturbed_damper(damper_preset(), factors, "perturbed"))


def assert_same_walk(got: WalkRun, want: WalkRun) -> None:
    """Two walks equal to the bit: every array, the events, the fall, the fault, the model and the controller."""
    for name in ARRAYS:
        a, b = getattr(got, name), getattr(want, name)
        assert a.shape == b.shape and a.dtype == b.dtype, name
        assert a.tobytes() == b.tobytes(), (name, np.flatnonzero(a.ravel() != b.ravel())[:5])
    assert got.heel_strikes == want.heel_strikes and got.toe_offs == want.toe_offs
    same = (got.fell, got.fault_time, got.actuator, got.controller)
    assert same == (want.fell, want.fault_time, want.actuator, want.controller)


def _python_controller(subject, precision: str):
    config = walk_controller_config(subject.damper, subject.walk.body_mass, subject.leg.g)
    step = functools.partial(walk_controller_step, single=precision == "float")
    return PhaseAware("semi-active", config, step_function=step)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_c_loop_walks_simulate_walks_walk_to_the_bit_with_the_generated_controller(subject, precision):
    want = simulate_walk(subject, _python_controller(subject, precision), 3)
    got = simulate_walk_c(subject, "semi-active", 3, precision=precision)
    assert len(want.heel_strikes) == 4 and not want.fell and set(want.gait_state) == set(range(5))
    assert_same_walk(got, want)


@pytest.mark.parametrize("controller", ["passive-0", "passive-max"])
def test_the_c_loop_walks_simulate_walks_walk_to_the_bit_with_a_passive_damper(subject, controller):
    assert_same_walk(simulate_walk_c(subject, controller, 3), simulate_walk(subject, controller, 3))


def test_the_faulted_walk_resumed_at_the_faults_heel_strike_is_simulate_walks_faulted_walk(subject):
    """The branch (the walk without the fault recorded to the fault's heel strike, the faulted walk resumed from
    there) gives both of simulate_walk's walks; the faulted one latched the fault and held the safe voltage."""
    branch = walk_and_fault(subject, strides=5, fault_at=0.0, fault_stride=3)
    assert branch.resumed
    assert_same_walk(branch.walk, simulate_walk(subject, "semi-active", 5))
    want = simulate_walk(subject, "semi-active", 4, fault_at=0.0, fault_stride=3)
    assert_same_walk(branch.fault, want)
    after = branch.fault.time >= want.fault_time
    safe = knee_controller_config(subject).safe_voltage
    assert want.fault_time == want.heel_strikes[3] and np.all(branch.fault.voltage[after] == safe)
    assert np.any(branch.walk.voltage[: after.size][after] > 0.0)  # without the fault the knee was resisting


@pytest.mark.parametrize("precision", ["double", "float"])
def test_a_walk_kept_at_its_last_heel_strike_and_walked_further_is_the_longer_walk(subject, precision):
    """record_walk is simulate_walk_c's walk; walk_further goes on from its last heel strike (the snapshot resumed
    without a fault) and gives the walk of more strides, to the bit."""
    run, record = record_walk(subject, 2, precision=precision)
    assert record.reached
    assert_same_walk(run, simulate_walk_c(subject, "semi-active", 2, precision=precision))
    assert_same_walk(walk_further(record, 4), simulate_walk_c(subject, "semi-active", 4, precision=precision))
    with pytest.raises(InputError, match="walks on to more strides"):
        walk_further(record, 2)


@pytest.mark.parametrize(
    "knee, controller, ends",
    [
        ("paper", "semi-active", "at its heel strike"),
        ("rotary", "passive-max", "stopped striding"),  # the brake held at Vmax locks the knee: the leg stops
        ("rotary", "passive-0", "fell"),  # the limp knee under 90 kg: three strides, then the body falls
    ],
)
def test_the_first_strides_of_a_walk_are_the_shorter_walk(knee, controller, ends):
    """WalkRun.first_strides: the shorter walk as it would have ended, where the longer one walked on, stopped or
    fell (a subject and controllers whose walks end each way)."""
    params = walking_subject(1.7, 90.0 if ends == "fell" else 70.0)
    params = with_knee(params, knee)
    longer = simulate_walk_c(params, controller, 6)
    assert {
        "at its heel strike": longer.complete_strides == 6 and not longer.fell,
        "stopped striding": longer.complete_strides < 3 and not longer.fell,
        "fell": longer.fell,
    }[ends]
    for strides in (1, 3, 5):
        assert_same_walk(longer.first_strides(strides), simulate_walk_c(params, controller, strides))


def test_a_fault_in_mid_swing_walked_from_the_start_is_simulate_walks(subject):
    want = simulate_walk(subject, "semi-active", 3, fault_at=70.0, fault_stride=1)
    assert_same_walk(simulate_walk_c(subject, "semi-active", 3, fault_at=70.0, fault_stride=1), want)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"controller": "torque"}, "controller"),
        ({"strides": 0}, "--strides"),
        ({"fault_at": 100.0}, "--fault-at"),
        ({"fault_at": math.nan}, "--fault-at"),
    ],
)
def test_the_c_loop_refuses_what_simulate_walk_refuses(subject, kwargs, words):
    args = {"controller": "semi-active", "strides": 2, **kwargs}
    with pytest.raises(InputError, match=words):
        simulate_walk_c(subject, **args)


def test_a_walk_whose_leg_stops_striding_ends_two_wearer_strides_after_its_last_heel_strike_in_c_as_in_python():
    """The rotary brake held at Vmax locks the 1.7 m, 70 kg subject's knee: two strides, then the foot stays down.
    Both loops end the walk :data:`STALLED` wearer strides after the last heel strike, not at the 20-stride cap,
    to the bit alike."""
    from prosthesis_sym.parameters import with_knee
    from prosthesis_sym.simulate.walk.simulation import STALLED

    subject = with_knee(walking_subject(1.7, 70.0), "rotary")
    want = simulate_walk(subject, "passive-max", 10)
    assert len(want.heel_strikes) == 3 and not want.fell
    stopped = want.heel_strikes[-1] + STALLED * want.reference.stride_time
    assert stopped < want.time[-1] <= stopped + want.Ts
    assert_same_walk(simulate_walk_c(subject, "passive-max", 10), want)
