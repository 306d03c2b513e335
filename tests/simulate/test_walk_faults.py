"""The walk's fault table (``simulate walk --faults``): every fault point in both failure modes at both hips, a
loss of power in the C loop is the :class:`PowerLoss` wrapper's walk in Python to the bit (the voltage 0 from
the fault on whatever the controller commands, the coil's current decaying), the resumed faulted walks are
:func:`simulate_walk_c`'s, one measured case of the rotary knee, and the command line's table and refusals."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from prosthesis_sym.model import layout
from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import (
    BUCKLE_DEG,
    FIRST_STEADY_STRIDE,
    SAFE_STANCE_KNEE,
    WEAK_HIP_STIFFNESS,
    Wearer,
    knee_controller_config,
    knee_voltage_max,
    simulate_walk,
    simulate_walk_c,
    stance_after,
    walk_and_faults,
)
from prosthesis_sym.simulate.walk.faults import (
    FAULT_MODES,
    FAULT_POINTS,
    VERDICTS,
    PowerLoss,
    fault_table,
    fault_verdict,
)
from prosthesis_sym.simulate.walk.simulation import PhaseAware

pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine"),
]

COIL = layout.walk_rotary_state().index("coil_current")
STRIDES = FIRST_STEADY_STRIDE + 2


@pytest.fixture(scope="module")
def rotary():
    return with_knee(walking_subject(), "rotary")


@pytest.fixture(scope="module")
def table(rotary):
    """The default rotary subject's fault table (about 4 s)."""
    return fault_table(rotary)


def test_the_fault_table_has_every_point_in_every_mode_at_both_hips(table, rotary):
    hips = list(table.unfaulted_peaks)
    assert hips == [Wearer().hip_stiffness, WEAK_HIP_STIFFNESS]
    keys = [(c.hip_stiffness, c.point, c.mode) for c in table.cases]
    assert keys == [(h, p, m) for h in hips for p in FAULT_POINTS for m in FAULT_MODES]
    modes = len(FAULT_MODES)
    assert [c.fault_at for c in table.cases[: modes * len(FAULT_POINTS) : modes]] == list(FAULT_POINTS.values())
    assert table.safe_voltage == knee_controller_config(rotary).safe_voltage
    assert table.voltage_max == knee_voltage_max(rotary)
    for c in table.cases:
        held = {"safe-state": table.safe_voltage, "power-loss": 0.0, "high-resistance": table.voltage_max}
        assert c.voltage == held[c.mode]
        assert c.verdict in VERDICTS and c.verdict == fault_verdict(c.stance_peak_deg, c.fell)
    assert all(math.isfinite(v) and v < SAFE_STANCE_KNEE for v in table.unfaulted_peaks.values())


def test_the_verdicts_follow_the_stance_limits():
    assert fault_verdict(SAFE_STANCE_KNEE, False) == "holds"
    assert fault_verdict(SAFE_STANCE_KNEE + 0.1, False) == "flexes"
    assert fault_verdict(BUCKLE_DEG + 0.1, False) == "buckles"
    assert fault_verdict(10.0, True) == "falls" and fault_verdict(math.nan, False) == "falls"


def test_a_loss_of_power_in_mid_stance_with_the_weak_hip_buckles_the_rotary_knee(table):
    """Measured with ROTARY_WALK_SETTINGS on the roll-over foot, its ankle at rest 0.15 rad plantarflexed, the
    support at 0.5 Hz forward (a pinned value: new settings move it, and this test with them): the weak hip's stance
    knee reaches 67.4 deg with no coil current from mid stance on, past the 35 deg of a buckle, where Vmax held from
    there keeps it at 13.0 deg; a loss of power at heel strike, before the knee has flexed, holds (17.0 deg)."""
    case = table.case(WEAK_HIP_STIFFNESS, "mid stance", "power-loss")
    assert case.stance_peak_deg == pytest.approx(67.36, abs=0.05)
    assert not case.fell and case.verdict == "buckles"
    assert table.unfaulted_peaks[WEAK_HIP_STIFFNESS] < SAFE_STANCE_KNEE < case.stance_peak_deg
    braked = table.case(WEAK_HIP_STIFFNESS, "mid stance", "high-resistance")
    assert braked.verdict == "holds" and braked.stance_peak_deg == pytest.approx(13.03, abs=0.05)
    early = table.case(WEAK_HIP_STIFFNESS, "heel strike", "power-loss")
    assert early.verdict == "holds" and early.stance_peak_deg == pytest.approx(16.97, abs=0.05)


def test_a_loss_of_power_in_c_is_the_python_walk_of_a_controller_whose_output_is_cut(rotary):
    """The controller here would hold Vmax after the fault; the power loss holds 0 V whatever it commands, in C (the
    latch with a safe voltage of 0) and in Python (:class:`PowerLoss` around the controller) alike, to the bit."""
    config = knee_controller_config(rotary, safe_voltage=knee_voltage_max(rotary))
    fault_at = 60.0
    _, (lost,) = walk_and_faults(rotary, ((fault_at, 0.0),), STRIDES, fault_strides=STRIDES, config=config)
    python = simulate_walk(rotary, PowerLoss(PhaseAware("semi-active", config)), STRIDES, fault_at=fault_at)
    c = lost.fault
    assert lost.resumed and c.fault_time == python.fault_time
    for name in ("time", "state", "outputs", "voltage"):
        assert np.array_equal(getattr(c, name), getattr(python, name)), name
    after = c.time >= c.fault_time
    assert np.all(c.voltage[after] == 0.0) and np.any(c.voltage[~after] > 0.0)
    current = c.state[after, COIL]
    assert current[0] > 0.0 and np.all(np.diff(current) <= 0.0)  # the coil's current decays with no voltage
    assert current[100] < 0.05 * current[0]  # within 100 ms: the coil's L/R is at most 15 ms


def test_the_resumed_faulted_walks_are_the_walks_from_the_start(rotary):
    """Each faulted walk resumed from the shared walk equals the whole faulted walk of ``simulate_walk_c``."""
    config = knee_controller_config(rotary)
    top = knee_voltage_max(rotary)
    faults = ((FAULT_POINTS["mid stance"], top), (80.0, None))
    _, branches = walk_and_faults(rotary, faults, STRIDES, fault_strides=STRIDES, config=config)
    for (fault_at, safe), branch in zip(faults, branches):
        whole = simulate_walk_c(
            rotary,
            "semi-active",
            STRIDES,
            config=dataclasses.replace(config, safe_voltage=top if safe is not None else config.safe_voltage),
            fault_at=fault_at,
        )
        assert branch.resumed and branch.fault.fault_time == whole.fault_time
        assert np.array_equal(branch.fault.state, whole.state) and np.array_equal(branch.fault.voltage, whole.voltage)
        assert branch.safe_voltage == (top if safe is not None else config.safe_voltage)


def test_a_fault_in_mid_stance_is_judged_on_the_rest_of_its_stance_too(rotary):
    run = simulate_walk_c(rotary, "semi-active", STRIDES, fault_at=FAULT_POINTS["mid stance"])
    peak, fell = stance_after(run)
    strike = run.heel_strikes[FIRST_STEADY_STRIDE]
    length = run.heel_strikes[FIRST_STEADY_STRIDE + 1] - strike
    rest = (run.time >= run.fault_time) & (run.time <= strike + 0.45 * length)
    assert rest.any() and not fell
    assert peak >= np.degrees(np.max(run.knee_flexion[rest]))


def test_the_command_line_prints_the_fault_table_and_writes_it_as_json(cli, table):
    result = cli("simulate", "walk", "--knee", "rotary", "--faults", "--json", "-")
    assert result.code == 0, result.err
    data = json.loads(result.out)
    assert data["knee"]["actuator"] == "rotary" and data["cases"] == [c.as_dict() for c in table.cases]
    text = cli("simulate", "walk", "--knee", "rotary", "--faults")
    assert text.code == 0
    rows = [line for line in text.out.splitlines() if "heel strike (0 %)" in line]
    assert len(rows) == 1
    cells = [cell.strip() for cell in re.split(r"\s{2,}", rows[0].strip())[1:]]
    cases = [table.case(hip, "heel strike", mode) for hip in table.unfaulted_peaks for mode in FAULT_MODES]
    assert cells == [f"{c.stance_peak_deg:.1f} deg {c.verdict}" for c in cases]  # each hip's modes, in order
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- walk_faults:begin -->\n```text\n(.*?)```\n<!-- walk_faults:end -->", readme, re.S)
    assert block is not None, "the README marks its fault table walk_faults"
    printed = text.out.splitlines()
    table_start = next(i for i, line in enumerate(printed) if line.lstrip().startswith("hip "))
    assert block.group(1).splitlines() == printed[table_start:], (
        "the README's fault table differs from what simulate walk --knee rotary --faults prints now: paste it again"
    )


@pytest.mark.parametrize(
    "args, words",
    [
        (["--fault-at", "10"], "--fault-at"),
        (["--targets"], "--targets"),
        (["--controller", "passive-0"], "--controller"),
        (["--hip-stiffness", "1"], "--hip-stiffness"),
    ],
)
def test_faults_with_an_option_it_cannot_honour_is_one_line_and_status_2(cli, args, words):
    result = cli("simulate", "walk", "--faults", *args)
    assert result.code == 2
    assert len(result.err_lines) == 1 and words in result.err_lines[0], result.err
