"""Active king-pin damper design: PD gains over speed that place the closed loop's rightmost root.

Modules: :mod:`.closed_loop` (the plant, the closed loop's matrix and characteristic function, its
certain rightmost roots), :mod:`.placement` (the gain search and :func:`design_gains`),
:mod:`.tables` (:class:`GainTable`).
"""

from shimmy_ros.analysis.active_design.closed_loop import closed_loop_matrix, closed_loop_roots, linear_plant
from shimmy_ros.analysis.active_design.placement import design_gains
from shimmy_ros.analysis.active_design.tables import GainTable

__all__ = [
    "GainTable",
    "closed_loop_matrix",
    "closed_loop_roots",
    "design_gains",
    "linear_plant",
]
