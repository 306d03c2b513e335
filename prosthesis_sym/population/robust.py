"""One controller for everybody: the PID that meets the full specification for the most subjects of a population.

What a team without the patient's data would fit first. The rule ("robust
minimax-fraction search"):

1. a *training* population, drawn like the sweep's (its own seed, default 2),
   each subject's plant linearized and discretized once;
2. the objective is a smooth count of the subjects that meet the full
   specification on the linear loop (the per-patient rule's score of
   :mod:`prosthesis_sym.design.patient`: continuous OV and ts, gain and phase
   margins; a subject counts when its score is below 1), ``mean(sigmoid((1 -
   score) / width))``, so that Nelder-Mead sees a slope where the plain fraction
   is flat;
3. Nelder-Mead over (Kp, Ki, Kd) of the filtered PID from the nominal
   root-locus PID (designed for the nominal subject: the paper's, or the leg
   of ``prosthesis-sym sweep --params``) and from the per-patient PID of the
   median subject, Ki >= 0 (what the embedded controller accepts).

The result is then evaluated like any controller, by the sweep
(:func:`prosthesis_sym.population.evaluate.evaluate_subject`) on the
nonlinear leg, on the training and on the test population (seed 1).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ..design import DesignSpec, desired_pole, knee_plant, pid_design, rootlocus_pid
from ..design.patient import linear_scorer, patient_designs
from ..design.pi import ControllerDesign
from ..parameters import LegParams, leg_preset
from ..runtime.leg import linear_model
from .sampling import PopulationSpec, sample_population

__all__ = ["RobustPID", "robust_pid", "TRAIN_SEED", "TRAIN_SUBJECTS"]

log = logging.getLogger(__name__)

TRAIN_SEED = 2
"""Seed of the training population (the test population is the sweep's, seed 1)."""
TRAIN_SUBJECTS = 100
SIGMOID_WIDTH = 0.05
"""Width of the smooth count [-, in score units]: a subject at score 0.95 counts 0.73, at 1.05 counts 0.27."""
EVALUATIONS = 300


@dataclass(frozen=True)
class RobustPID:
    """The robust PID and how it was found.

    Attributes
    ----------
    design : ControllerDesign
    train_fraction_linear : float [-]
        Fraction of the training subjects meeting the full specification on the linear loop (score < 1).
    train : PopulationSpec
    evaluations : int
    """

    design: ControllerDesign
    train_fraction_linear: float
    train: PopulationSpec
    evaluations: int


def robust_pid(spec: DesignSpec | None = None, train: PopulationSpec | None = None,
               nominal_leg: LegParams | None = None) -> RobustPID:
    """Fit the robust PID on the training population (see the module docstring).

    Parameters
    ----------
    spec : DesignSpec, optional
        Default: the paper's specifications.
    train : PopulationSpec, optional
        Default: :data:`TRAIN_SUBJECTS` subjects of seed :data:`TRAIN_SEED`.
    nominal_leg : LegParams, optional
        The nominal subject, whose root-locus PID is the first start (default: the paper's leg).
    """
    spec = spec or DesignSpec()
    train = train or PopulationSpec(subjects=TRAIN_SUBJECTS, seed=TRAIN_SEED)
    subjects = sample_population(train)
    plants = [knee_plant(linear_model(s.leg()), spec.sample_time_s) for s in subjects]
    scorers = [linear_scorer(plant, spec) for plant in plants]
    Ts = spec.sample_time_s
    pole = math.exp(-1.0)
    nominal_plant = knee_plant(linear_model(nominal_leg or leg_preset("paper")), Ts)
    nominal = rootlocus_pid(nominal_plant, desired_pole(spec), spec)
    median = sorted(range(len(subjects)), key=lambda i: subjects[i].body_mass_kg)[len(subjects) // 2]
    patient = patient_designs(plants[median], spec).pid
    count = [0]

    def design(v) -> ControllerDesign:
        return pid_design(v[0], abs(v[1]), v[2], pole, Ts, name="robust PID")

    def scores(v) -> np.ndarray:
        d = design(v)
        return np.array([score(d) for score in scorers])

    def cost(v) -> float:
        count[0] += 1
        z = np.clip((1.0 - scores(v)) / SIGMOID_WIDTH, -50.0, 50.0)
        return -float(np.mean(1.0 / (1.0 + np.exp(-z))))

    best = None
    for start in (nominal, patient):
        x0 = np.array([start.Kp, start.Ki, start.Kd])
        simplex = np.vstack([x0] + [x0 + np.eye(3)[i] * 0.2 * max(abs(x0[i]), 0.5) for i in range(3)])
        res = minimize(cost, x0, method="Nelder-Mead",
                       options={"initial_simplex": simplex, "maxfev": EVALUATIONS // 2, "fatol": 1e-4})
        if best is None or res.fun < best.fun:
            best = res
    final = design(best.x)
    fraction = float(np.mean(scores(best.x) < 1.0))
    placement = (f"robust minimax-fraction search: Nelder-Mead on the smooth count of {len(subjects)} training "
                 f"subjects (seed {train.seed}) meeting the full specification on the linear loop; "
                 f"{100 * fraction:.1f} % of them do")
    log.info("robust PID: %s, training fraction %.3f, %d evaluations", final, fraction, count[0])
    return RobustPID(pid_design(final.Kp, final.Ki, final.Kd, pole, Ts, name="robust PID", placement=placement),
                     fraction, train, count[0])
