"""Guards for sensors in a simulation loop: pickling, the model a data belongs to, and warnings that
point at the user's line (argument checks: :mod:`raysensor.checks`)."""

from __future__ import annotations

import functools
import os
import sys
import warnings
import weakref
import zlib
from pathlib import Path

import mujoco
import numpy as np
import warp as wp

# A library prints nothing on stdout: Warp's banner and its "Module ... loaded" lines are info messages.
# Set wp.config.log_level = wp.LOG_INFO after importing raysensor to see them.
if wp.config.log_level == wp.LOG_INFO:
    wp.config.log_level = wp.LOG_WARNING

_PACKAGE_DIR = str(Path(__file__).resolve().parent) + os.sep


def warn(message: str, category: type[Warning] = UserWarning) -> None:
    """``warnings.warn`` attributed to the first caller outside raysensor (the user's line)."""
    frame, level = sys._getframe(1), 2
    while frame is not None and frame.f_code.co_filename.startswith(_PACKAGE_DIR):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)


class RebuildOnLoad:
    """Pickles as its constructor's keyword arguments (the MjModel among them) and the attributes named
    in ``_pickled_state``: loading builds the object anew from them (Warp arrays and kernels are
    not pickled)."""

    _init_kwargs: dict
    _pickled_state: tuple[str, ...] = ()

    def __reduce__(self):
        state = {name: getattr(self, name) for name in self._pickled_state}
        return functools.partial(type(self), **self._init_kwargs), (), state or None


# what raysensor reads of a model's structure: two models alike in these cast alike on each other's MjData
_SIZES = ("nbody", "ngeom", "ncam", "nsite", "nmesh", "nmeshvert", "nmeshface", "nhfield", "nhfielddata")
_ARRAYS = ("body_parentid", "body_weldid", "geom_type", "geom_bodyid", "geom_dataid", "cam_bodyid", "site_bodyid",
           "mesh_vertadr", "mesh_vertnum", "mesh_faceadr", "mesh_facenum", "mesh_vert", "mesh_face",
           "hfield_nrow", "hfield_ncol", "hfield_adr")
_FINGERPRINTS: "weakref.WeakKeyDictionary[mujoco.MjModel, tuple]" = weakref.WeakKeyDictionary()


def fingerprint(model: mujoco.MjModel) -> tuple:
    """The model's sizes and a CRC of the structural arrays raysensor reads (kept per model object:
    computed once)."""
    found = _FINGERPRINTS.get(model)
    if found is None:
        crc = 0
        for name in _ARRAYS:
            crc = zlib.crc32(np.ascontiguousarray(getattr(model, name)).tobytes(), crc)
        found = _FINGERPRINTS[model] = (*(getattr(model, n) for n in _SIZES), crc)
    return found


def same_model(a: mujoco.MjModel, b: mujoco.MjModel) -> bool:
    """``a`` is ``b``, or an equal copy of it (as a pickled MjData carries: ``d2.model is m2`` is false):
    the same :func:`fingerprint` and geom sizes as they are now."""
    return a is b or (fingerprint(a) == fingerprint(b) and np.array_equal(a.geom_size, b.geom_size))
