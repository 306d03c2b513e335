"""The paper's printed design numbers (MODEL.md section 4).

These are the paper's claims, shown in the report's "paper" column beside the
values the toolkit derives itself. They are never used in any computation of
a design: every toolkit value is computed from the specifications and the
linear model, and only the verdict lines compare against this table.
"""

from __future__ import annotations

__all__ = ["PAPER_CLAIMS"]

PAPER_CLAIMS: dict[str, object] = {
    "xi": 0.5912,                        # [-]
    "wn": 3.3832,                        # [rad/s]
    "wd": 2.7288,                        # [rad/s]
    "z_abs": 0.8237,                     # [-]
    "z_angle_rad": 0.2647,               # [rad] (printed also as 15.1656 deg)
    "z_angle_deg": 15.1656,              # [deg]
    "z": complex(0.795, 0.2155),         # [-]
    "controller_angle_deg": -192.5681,   # [deg]
    "overshoot_pct": 10.0,               # [%] "about 10 %" (Figure 7)
    "settling_time_s": 2.0,              # [s] "about 2 s" (Figure 7), band not stated
}
"""Printed claims, keyed by quantity. Checks only: never inputs."""
