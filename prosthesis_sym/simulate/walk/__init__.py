"""Walking: whole strides of the loaded leg with the wearer, the ground and the knee's controller.

- :mod:`.reference`: Winter's normal-gait ensemble, the wearer's reference (Fourier series and splines);
- :mod:`.simulation`: the wearer, the controllers, :func:`simulate_walk`, the metrics, the targets and faults;
- :mod:`.schedule`: the rotary knee's controller settings fitted to each wearer (stature and body-mass index);
- :mod:`.stepper` and :mod:`.c_driver`: the compiled RK4 step of the walk and the whole sampled walk in C;
- :mod:`.c_loop`: :func:`simulate_walk_c` and :func:`walk_and_fault`, the walk in one C call;
- :mod:`.faults`: :func:`~.faults.fault_table`, the faults by point and failure mode (``simulate walk --faults``);
- :mod:`.figures`: :func:`~.figures.walk_figures`, what ``simulate walk --plot`` draws.

The public API of the walk (``from prosthesis_sym.simulate.walk import simulate_walk``) is every name of the
``__all__`` of :mod:`.reference`, :mod:`.schedule`, :mod:`.simulation` and :mod:`.c_loop`, taken from those lists (a name added to
one of them is exported here with it). The engine's parts (:mod:`.stepper`, :mod:`.c_driver`), the drawing
(:mod:`.figures`) and the fault table (:mod:`.faults`) are imported by their module's name.
"""

from __future__ import annotations

from . import c_loop, reference, schedule, simulation
from .c_loop import *  # noqa: F403
from .reference import *  # noqa: F403
from .schedule import *  # noqa: F403
from .simulation import *  # noqa: F403

__all__: list[str] = []
__all__ += reference.__all__
__all__ += schedule.__all__
__all__ += simulation.__all__
__all__ += c_loop.__all__
