"""raysensor: ray-cast sensors for MuJoCo models, on Warp kernels."""

from . import effects, io, patterns
from .camera import DepthCamera, DepthFrame
from .lidar import Lidar, Scan
from .rangefinder import Rangefinders, rangefinders
from .scene import RayHits, Scene, ray

__all__ = ["DepthCamera", "DepthFrame", "Lidar", "Rangefinders", "RayHits", "Scan", "Scene", "effects", "io",
           "patterns", "rangefinders", "ray"]
