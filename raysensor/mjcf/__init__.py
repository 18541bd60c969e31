"""Sensors declared in the model file and filled in by ``mj_step`` / ``mj_forward``: raysensor's lidars
and depth cameras as MuJoCo user sensors.

A declared sensor is a ``<user>`` sensor and a ``<custom><text name="raysensor:NAME" data="..."/>``
whose data is ``lidar`` or ``depth`` followed by ``key=value`` items (:data:`KEYS`) and effects, named
as their :mod:`raysensor.effects` class in snake_case (:data:`EFFECTS`): ``dropout=0.02`` is
``Dropout(0.02)`` (values in the class's parameter order), ``range_noise.s1=0.001`` names a
parameter, a bare ``intensity`` takes the defaults. :func:`attach` builds the sensors and installs
MuJoCo's sensor callback, which writes each sensor's values (:func:`values`) into its ``sensordata``.

The modules: ``keys`` (the text's keys, effects and values), ``declare`` (parsing a text, the model's
declarations, a sensor's sensordata), ``spec`` (the MjSpec writers), ``callback`` (MuJoCo's sensor
callback and its guards) and ``attached`` (the attached sensors).
"""

from .attached import AttachedSensors, attach, step_of
from .declare import Declaration, DeclarationError, declarations, parse, values
from .keys import EFFECTS, KEYS, PREFIX, key_table
from .spec import add_depth_camera, add_lidar

__all__ = ["EFFECTS", "KEYS", "PREFIX", "AttachedSensors", "Declaration", "DeclarationError", "add_depth_camera",
           "add_lidar", "attach", "declarations", "key_table", "parse", "step_of", "values"]
