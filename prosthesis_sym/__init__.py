"""prosthesis-sym: symbolic-to-numeric model generation for an MR-damped transfemoral prosthesis.

The pipeline is visible in the sub-packages, on two shared lower layers:

- ``model``: the names, units and order of every model vector (``model/layout.py``);
- ``control``: feedback laws (PI, PID, lead-lag) and the embedded knee controller's step;
- ``symbolic``: SymPy only; the leg (Euler-Lagrange), the MR damper (modified Bouc-Wen),
  linearization;
- ``codegen``: SymPy to CasADi functions, C sources and equation documents in ``generated/``;
- ``runtime``: loading the generated functions, integrators, simulations;
- ``design``: specifications, root locus, PI/PID designs, verification (never imports SymPy);
- ``population``: Dask population sweeps; ``cli``: the command line.

``prosthesis_sym.layers`` holds the matrix of allowed imports between the layers.
"""

from .version import __version__

__all__ = ["__version__"]
