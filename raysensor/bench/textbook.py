"""The sphere by the textbook quadratic (b^2 - ac), kept only to measure what it costs in accuracy:
importing :mod:`raysensor.bench` registers it as ``Scene(method="textbook")``."""

from typing import Any

import warp as wp

from ..kernels.geoms import register_method
from ..kernels.primitives import nearest_root
from ..kernels.types import GEOM_SPHERE


@wp.func
def ray_sphere_textbook(o: Any, u: Any, length: Any, limit: Any, pos: Any, rot: Any, size: Any, data: int,
                        assets: Any):
    """:func:`raysensor.kernels.geoms.ray_sphere`'s signature; the roots -b -+ sqrt(b^2 - c)."""
    zero = type(length)(0.0)
    f = o - pos
    b = wp.dot(f, u)
    disc = b * b - (wp.dot(f, f) - size[0] * size[0])
    s = wp.sqrt(wp.max(disc, zero))
    return nearest_root(disc >= zero, -b - s, -b + s), int(0)


register_method("textbook", {GEOM_SPHERE: ray_sphere_textbook})
