"""Numerical runtime: loading generated functions, integrators and simulations."""
