"""raysensor: ray-cast sensors for MuJoCo models, on Warp kernels."""

from . import patterns
from .lidar import Lidar, Scan
from .rangefinder import Rangefinders, rangefinders
from .scene import RayHits, Scene, ray

__all__ = ["Lidar", "Rangefinders", "RayHits", "Scan", "Scene", "patterns", "rangefinders", "ray"]
