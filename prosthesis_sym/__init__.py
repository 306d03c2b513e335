"""prosthesis-sym: symbolic-to-numeric model generation for an MR-damped transfemoral prosthesis.

The pipeline is visible in the sub-packages:

``symbolic``  SymPy only: the leg (Euler-Lagrange), the MR damper (modified Bouc-Wen),
              linearization.
``codegen``   SymPy -> CasADi functions, C sources and equation documents in ``generated/``.
``runtime``   loading the generated functions, integrators, simulations.
``design``    specifications, root locus, digital PI, verification (never imports SymPy).
"""

__version__ = "0.1.0"
