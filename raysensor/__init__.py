"""raysensor: ray-cast sensors for MuJoCo models, on Warp kernels."""

from .scene import RayHits, Scene, ray

__all__ = ["RayHits", "Scene", "ray"]
