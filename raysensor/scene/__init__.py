"""The cast against a model's geoms: the model side (:mod:`.tables`: which geoms, their sizes and
triangle sets), the data side (:mod:`.poses`: poses and culling trees per state), one cast
(:mod:`.casting`) and the facade over them (:mod:`.scene`: :class:`Scene`, :func:`ray`)."""

from .casting import RayHits, Readings
from .poses import Poses
from .scene import Scene, ray
from .tables import geom_mask

__all__ = ["Poses", "RayHits", "Readings", "Scene", "geom_mask", "ray"]
