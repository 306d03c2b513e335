"""Population robustness: Monte Carlo sweeps over subjects and damper tolerances on Dask.

- :mod:`.sampling`: the reproducible population (height, body mass, damper within tolerance);
- :mod:`.evaluate`: one subject, every controller, linear and nonlinear loop (runs in the workers);
- :mod:`.engine`: the sweep on ``dask.distributed`` (embedded LocalCluster or an existing scheduler);
- :mod:`.results`: the table (Parquet, CSV), the summary and the figures.

No SymPy here: everything numeric comes from the generated functions.
"""

from .sampling import PopulationSpec, Subject, sample_population

__all__ = ["PopulationSpec", "Subject", "sample_population"]
