"""A numeric linear state-space model: the contract between linearization and design.

Plain numpy, no SymPy, so that ``design/`` and ``runtime/`` can use it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["LinearModel"]


@dataclass(frozen=True)
class LinearModel:
    """``dx = A x + B u``, ``y = C x + D u`` about an operating point.

    Attributes
    ----------
    A : ndarray, shape(n, n) [1/s or 1/s^2]
    B : ndarray, shape(n, m) [rad/(N m s^2)]
    C : ndarray, shape(p, n) [-]
    D : ndarray, shape(p, m)
    state, input, output : tuple of str
        Names, in the order of the rows and columns.
    x_eq : ndarray, shape(n,)
        State about which the model was taken.
    u_eq : ndarray, shape(m,)
        Input there (all N generalized forces of the leg) [N m].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state: tuple[str, ...]
    input: tuple[str, ...]
    output: tuple[str, ...]
    x_eq: np.ndarray = field(default_factory=lambda: np.zeros(0))
    u_eq: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def to_statespace(self):
        """The model as a continuous python-control ``StateSpace`` with named signals."""
        import control

        return control.ss(
            self.A, self.B, self.C, self.D, states=list(self.state), inputs=list(self.input), outputs=list(self.output)
        )

    def channel(self, input_name: str, output_name: str) -> LinearModel:
        """The single-input single-output part from ``input_name`` to ``output_name``."""
        try:
            j = self.input.index(input_name)
            i = self.output.index(output_name)
        except ValueError:
            raise KeyError(
                f"no channel {input_name} -> {output_name}; inputs {self.input}, outputs {self.output}"
            ) from None
        return LinearModel(
            self.A,
            self.B[:, [j]],
            self.C[[i], :],
            self.D[[i]][:, [j]],
            self.state,
            (input_name,),
            (output_name,),
            self.x_eq,
            self.u_eq,
        )

    def to_json_dict(self) -> dict[str, Any]:
        """The machine-readable contract of ``prosthesis-sym linearize --json``."""
        return {
            "state": list(self.state),
            "input": list(self.input),
            "output": list(self.output),
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "x_eq": self.x_eq.tolist(),
            "u_eq": self.u_eq.tolist(),
        }

    @classmethod
    def from_json_dict(cls, data: dict[str, Any]) -> LinearModel:
        return cls(
            np.array(data["A"], float),
            np.array(data["B"], float),
            np.array(data["C"], float),
            np.array(data["D"], float),
            tuple(data["state"]),
            tuple(data["input"]),
            tuple(data["output"]),
            np.array(data.get("x_eq", []), float),
            np.array(data.get("u_eq", []), float),
        )

    def dumps(self) -> str:
        return json.dumps(self.to_json_dict(), indent=2)
