"""The brush tyre with partial sliding: the delayed tyre's caster with a friction limit (beregi2019brush).

Sources (keys of REFERENCES.md): beregi2019brush, eqs (2)-(12), (6), (31)-(37), Table 1. The package
holds, top to bottom:

* :mod:`~shimmy_ros.models.brush_sliding.model`: the :class:`BrushSliding` model (parameters, the
  numpy method-of-lines right-hand side and stepping, outputs); registered as ``brush_sliding``;
* :mod:`~shimmy_ros.models.brush_sliding.compiled`: the same stepping compiled by numba, looping over
  the members of an ensemble (one system is an ensemble of one);
* :mod:`~shimmy_ros.models.brush_sliding.rear_zone`: the exact integral over the rear sliding zone,
  elementwise, shared by both paths.
"""

from shimmy_ros.models.brush_sliding.model import BrushSliding

__all__ = ["BrushSliding"]
