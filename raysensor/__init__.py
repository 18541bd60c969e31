"""raysensor: ray-cast sensors for MuJoCo models, on Warp kernels."""

import sys as _sys

from . import effects, io
from .mjcf import AttachedSensors, add_depth_camera, add_lidar, attach
from .sensors import patterns
from .sensors.camera import DepthCamera, DepthFrame
from .sensors.lidar import Lidar, Scan
from .sensors.rangefinder import Rangefinders, rangefinders
from .scene import RayHits, Scene, ray

# `from raysensor.patterns import vlp16` as before patterns moved into sensors/
_sys.modules[__name__ + ".patterns"] = patterns

__all__ = ["AttachedSensors", "DepthCamera", "DepthFrame", "Lidar", "Rangefinders", "RayHits", "Scan", "Scene",
           "add_depth_camera", "add_lidar", "attach", "effects", "io", "patterns", "rangefinders", "ray"]
