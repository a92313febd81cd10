"""The delayed tyre: a towed caster whose elastic tyre's contact-line deformation has memory (delay 2a/V).

Sources (keys of REFERENCES.md): beregi2019brush, eqs (2)-(12), (52), Table 1; takacs2005thesis,
ch. 3, eqs (8), (9), (27)-(35). The package holds, top to bottom:

* :mod:`~shimmy_ros.models.delayed_tyre.model`: the :class:`DelayedTyre` model (equations,
  parameters, method-of-lines right-hand side, outputs); registered as ``delayed_tyre``;
* :mod:`~shimmy_ros.models.delayed_tyre.stepping`: its RK4 / SSP-RK3 sub-steps and the exact
  one-step matrix of the linear model;
* :mod:`~shimmy_ros.models.delayed_tyre.characteristic`: the characteristic function D(lambda) of
  straight rolling (brush paper (52)) and its Chebyshev collocation matrix;
* :mod:`~shimmy_ros.models.delayed_tyre.patch`: the contact-patch grids (Chebyshev, upwind), also
  used by :class:`~shimmy_ros.models.brush_sliding.BrushSliding`.
"""

from shimmy_ros.models.delayed_tyre.characteristic import characteristic_function, collocation_matrix
from shimmy_ros.models.delayed_tyre.model import DelayedTyre
from shimmy_ros.models.delayed_tyre.patch import ContactPatch, contact_patch

__all__ = ["ContactPatch", "DelayedTyre", "characteristic_function", "collocation_matrix", "contact_patch"]
