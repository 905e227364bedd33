"""uavjax: batched constrained multi-objective evolution in JAX, and UAV path planning with
ANSGA-III-PPS (Shen et al., Drones 2021).

Layers: the UAV model (:mod:`uavjax.terrain`, :mod:`uavjax.scenarios`, :mod:`uavjax.paths`,
:mod:`uavjax.problem`), the generic engine (:mod:`uavjax.engine`), the algorithms that compose
them (:mod:`uavjax.algorithms`), the metrics (:mod:`uavjax.metrics`) and the user's side
(:mod:`uavjax.run`, :mod:`uavjax.plot`, :mod:`uavjax.export`).
"""

from uavjax.api import optimize
from uavjax.engine.core import Algorithm, Population, Problem
from uavjax.engine.registry import names as algorithms_list
from uavjax.engine.runner import Result

__all__ = ["Algorithm", "Population", "Problem", "Result", "algorithms_list", "optimize"]
__version__ = "0.1.0"
