"""Numerics without physics: the bottom layer of the package (numpy only, imports no other subpackage).

:mod:`~shimmy_ros.numerics.delay_roots`: Chebyshev collocation tools (points, differentiation
matrix, Clenshaw-Curtis weights) and the rightmost characteristic roots of linear delay equations
by collocation, resolution doubling and Newton refinement.
"""

from shimmy_ros.numerics.delay_roots import (
    chebyshev_differentiation_matrix,
    chebyshev_points,
    clenshaw_curtis_weights,
    newton_refine,
    rightmost_roots,
    sort_rightmost_last_axis,
)

__all__ = [
    "chebyshev_differentiation_matrix",
    "chebyshev_points",
    "clenshaw_curtis_weights",
    "newton_refine",
    "rightmost_roots",
    "sort_rightmost_last_axis",
]
