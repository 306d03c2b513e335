"""The per-patient design's verdicts and the redesign sweep's chosen designs, pinned: a change made for speed
must leave every chosen gain, every printed verdict and slack, every perturbed leg's verdict as it was.

``pinned_results.json`` holds the values the code gave before its exact and dense reads were batched over the
perturbed legs (``prosthesis-sym design --height 1.93 --mass 128 --json``, and the patient columns of the
first two subjects of the default 20-subject population, ``sweep --redesign``). Strings, booleans and
counts must be equal; numbers equal to 1e-9 relative (the computation is deterministic: the allowance is for
another BLAS's rounding of the last bits, far below any printed digit), except downstream of the root-locus
PID's Kd (:data:`ROOT_LOCUS_REL`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

PINNED = json.loads((Path(__file__).with_name("pinned_results.json")).read_text())

REL = 1e-9
"""Relative agreement of a pinned number: a deterministic computation, another BLAS's last bits."""
ROOT_LOCUS_REL = 1e-5
"""Relative agreement downstream of the root-locus PID's Kd (its gains, margins, slacks and metrics).

``rootlocus_pid`` picks Kd by a bounded scalar minimisation to ``xatol = 1e-6`` [N m s/rad]: Kd is determined to
that, 6e-7 of the 1.73 of the 1.93 m subject, and its path follows the cost's last bits. Between OpenBLAS's
kernels (Prescott, Haswell and SkylakeX, ``OPENBLAS_CORETYPE``) the gains moved 1e-10 to 6e-10 and the margins,
through the loop's crossings, 1e-9 to 5.7e-9 relative; 1e-5 is the minimiser's tolerance with room for the
margins' amplification (about ten times the gains' shift here)."""


def _rel(where: str) -> float:
    return ROOT_LOCUS_REL if "pid_redesign" in where or "root-locus PID" in where else REL


def _assert_same(got, want, where: str) -> None:
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), where
        for k in want:
            _assert_same(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want)):
            _assert_same(g, w, f"{where}[{i}]")
    elif isinstance(want, bool) or want is None or isinstance(want, (str, int)):
        assert got == want, where
    else:
        assert isinstance(got, float) and got == pytest.approx(want, rel=_rel(where), abs=1e-12), where


def test_design_1_93_m_128_kg_keeps_its_pinned_gains_verdicts_and_slacks(cli):
    result = cli("design", "--height", "1.93", "--mass", "128", "--json", "-")
    assert result.code == 0, result.err
    report = json.loads(result.out)
    want = PINNED["design"]
    assert report["chosen"] == want["chosen"] and report["meets_specs"] == want["meets_specs"]
    _assert_same(report["slack"], want["slack"], "slack")
    got = [
        {
            "name": r["name"],
            "Kp": r["Kp"],
            "Ki": r["Ki"],
            "Kd": r["Kd"],
            "meets_specs": r["meets_specs"],
            "failing": r["failing"],
            "slack": r["slack"],
            "verdict": r["verdict"],
            "perturbed_meets": r["perturbed"]["meets_specs"],
            "perturbed_failing": [[f["leg"], f["requirements"]] for f in r["perturbed"]["failing"]],
            "perturbed_worst": {k: {"value": w["value"], "leg": w["leg"]} for k, w in r["perturbed"]["worst"].items()},
        }
        for r in report["designs"]
    ]
    for design, pinned in zip(got, want["designs"]):
        _assert_same(design, pinned, f"designs[{pinned['name']}]")
    assert len(got) == len(want["designs"])


def test_redesign_sweep_subjects_keep_their_pinned_patient_columns():
    from prosthesis_sym.population.evaluate import evaluate_subject, nominal_context
    from prosthesis_sym.population.sampling import PopulationSpec, sample_population

    ctx = nominal_context(redesign=True)
    subjects = sample_population(PopulationSpec(subjects=20))
    for subject, want in zip(subjects, PINNED["sweep_subjects"]):
        row = evaluate_subject(subject, ctx)
        got = {
            k: None if isinstance(v, float) and math.isnan(v) else (v.item() if hasattr(v, "item") else v)
            for k, v in row.items()
            if k in want
        }
        _assert_same(got, want, f"subject {subject.index}")
