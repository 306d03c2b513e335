"""The paper's printed equations (1) and (2), compared with the derivation.

These are the equations as the paper prints them (MODEL.md section 1), kept
to show the reader where the derivation and the paper agree and where the
paper's text is wrong; nothing is computed from them.

Finding: equation (2) prints its coupling term as ``theta2'' m2 l1 r2
cos(theta1 - theta2)``; the Euler-Lagrange derivation gives ``theta1''``
there. With ``theta2''`` the mass matrix would not be symmetric (kinetic
energy is a quadratic form, so it must be), and the paper's own A and B
follow only from ``theta1''`` (tests check both).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .leg import LegModel

__all__ = ["paper_equations", "PaperDifference", "compare_with_paper"]


def paper_equations(model: LegModel) -> tuple[sp.Expr, sp.Expr]:
    """The right-hand sides of the paper's (1) and (2), tau1 and tau2, as printed."""
    s = model.symbols
    th1, th2 = s.q[:2]
    w1, w2 = s.qd[:2]
    a1, a2 = s.qdd[:2]
    m1, m2 = s.m[:2]
    l1 = s.l[0]
    r1, r2 = s.r[:2]
    b1, b2 = s.beta[:2]
    g = s.g
    tau1 = (
        a1 * (m1 * r1**2 + m2 * l1**2)
        + m2 * l1 * r2 * a2 * sp.cos(th1 - th2)
        + m2 * l1 * r2 * w2**2 * sp.sin(th1 - th2)
        + (m1 * r1 + m2 * l1) * g * sp.sin(th1)
        + b1 * w1
    )
    tau2 = (
        a2 * m2 * l1 * r2 * sp.cos(th1 - th2)
        + m2 * r2**2 * a2
        - m2 * l1 * r2 * w1**2 * sp.sin(th1 - th2)
        + m2 * r2 * g * sp.sin(th2)
        + b2 * w2
    )
    return tau1, tau2


@dataclass(frozen=True)
class PaperDifference:
    """One equation of the paper against the derivation (point masses, as the paper)."""

    equation: str
    paper: sp.Expr
    derived: sp.Expr
    difference: sp.Expr

    @property
    def agrees(self) -> bool:
        return self.difference == 0


def compare_with_paper(model: LegModel) -> list[PaperDifference]:
    """Compare the 2-segment derivation with the paper's (1) and (2), term by term."""
    if model.segments != 2:
        raise ValueError("the paper's equations are for 2 segments")
    s = model.symbols
    point_masses = {i: 0 for i in s.inertia}
    out = []
    for j, printed in enumerate(paper_equations(model)):
        derived = sp.expand(model.equations[j] + s.tau[j]).subs(point_masses)
        out.append(PaperDifference(f"({j + 1})", printed, derived, sp.factor(sp.expand(derived - printed))))
    return out
