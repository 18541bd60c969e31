"""Argument checks: each returns the value as raysensor uses it, or raises a TypeError / ValueError
that names the argument and what was expected."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import warp as wp

NGROUP = mujoco.mjNGROUP  # 6
PRECISION_NAMES = ("float32", "float64")


def check_threads(threads) -> int | None:
    """``threads``: None (one per CPU core) or an int >= 1."""
    if threads is None:
        return None
    if isinstance(threads, (bool, np.bool_)) or not isinstance(threads, (int, np.integer)):
        raise TypeError(f"threads must be None or an int >= 1, got {type(threads).__name__} {threads!r}")
    if threads < 1:
        raise ValueError(f"threads must be None or an int >= 1, got {threads}")
    return int(threads)


def check_pose(what: str, name: str, xpos: np.ndarray, xmat: np.ndarray) -> None:
    """Refuse a frame pose that ``mj_forward`` never filled or that diverged: ``xpos`` (W, 3) must be
    finite and ``xmat`` (W, 9) finite and non-zero. ``what`` is e.g. "camera", ``name`` its name."""
    xpos, xmat = np.asarray(xpos).reshape(-1, 3), np.asarray(xmat).reshape(-1, 9)
    if math.isfinite(xpos.sum() + xmat.sum()) and xmat.any(axis=1).all():  # the usual case, in few passes
        return
    bad = ~(np.isfinite(xpos).all(axis=1) & np.isfinite(xmat).all(axis=1) & np.any(xmat != 0, axis=1))
    if bad.any():
        w = int(np.flatnonzero(bad)[0])
        where = f" in world {w}" if len(bad) > 1 else ""
        prefix = {"camera": "cam_", "body": ""}.get(what, what + "_")  # MjData's fields: cam_xpos, xpos, site_xpos
        raise ValueError(f"{what} {name!r} has no valid pose{where} ({prefix}xpos = {xpos[w].tolist()}, "
                         f"{prefix}xmat = {xmat[w].tolist()}): call mujoco.mj_forward(model, data) or "
                         "mujoco.mj_kinematics(model, data) after setting the state, and check that it is finite")


def check_vector(name: str, value, size: int) -> np.ndarray:
    """``value`` as ``size`` finite float64s; TypeError or ValueError naming ``name`` otherwise."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be {size} numbers, got {value!r}") from None
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r}")
    return v


def check_geomgroup(geomgroup) -> np.ndarray | None:
    """mj_ray's ``geomgroup``: None or NGROUP flags, as uint8 0/1."""
    if geomgroup is None:
        return None
    try:
        arr = np.asarray(geomgroup)
    except Exception as err:  # noqa: BLE001 - any conversion failure is a type error for the user
        raise TypeError(f"geomgroup must be None or a sequence of {NGROUP} flags, got {type(geomgroup).__name__}") from err
    if arr.shape != (NGROUP,) or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(f"geomgroup must be None or {NGROUP} numeric flags, got shape {arr.shape} dtype {arr.dtype}")
    return arr.astype(np.uint8) if arr.dtype == bool else (arr != 0).astype(np.uint8)


def check_bodyexclude(model: mujoco.MjModel, bodyexclude) -> int:
    """mj_ray's ``bodyexclude``: -1 or a body id of ``model``."""
    if isinstance(bodyexclude, (bool, np.bool_)) or not isinstance(bodyexclude, (int, np.integer)):
        raise TypeError(f"bodyexclude must be an int body id or -1, got {type(bodyexclude).__name__}")
    if not -1 <= bodyexclude < model.nbody:
        raise ValueError(f"bodyexclude must be -1 or a body id in [0, {model.nbody - 1}], got {bodyexclude}")
    return int(bodyexclude)


def object_id(model: mujoco.MjModel, objtype: mujoco.mjtObj, value, what: str) -> int:
    """The id of a camera, site, ... given by name or id; ValueError/TypeError naming the bad value."""
    count = {mujoco.mjtObj.mjOBJ_CAMERA: model.ncam, mujoco.mjtObj.mjOBJ_SITE: model.nsite,
             mujoco.mjtObj.mjOBJ_BODY: model.nbody}[objtype]
    if isinstance(value, str):
        found = mujoco.mj_name2id(model, objtype, value)
        if found < 0:
            names = [mujoco.mj_id2name(model, objtype, i) for i in range(count)]
            raise ValueError(f"{what} {value!r} is not in the model; its {what}s are {names}")
        return found
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{what} must be a {what} name or an int id, got {type(value).__name__}")
    if not 0 <= value < count:
        raise ValueError(f"{what} id must be in [0, {count - 1}], got {value}" if count else
                         f"{what}: the model has no {what}s")
    return int(value)


def check_device(device) -> wp.Device:
    """The Warp device named by ``device`` (a name or a ``wp.Device``); ValueError naming the devices
    otherwise."""
    try:
        return wp.get_device(device)
    except Exception as err:  # noqa: BLE001 - Warp raises several types for unknown devices
        names = [d.alias for d in wp.get_devices()]
        raise ValueError(f"device must be one of {names}, got {device!r}") from err


def check_precision(precision) -> str:
    """``precision`` if it is "float32" or "float64"; ValueError otherwise."""
    if precision not in PRECISION_NAMES:
        raise ValueError(f"precision must be one of {list(PRECISION_NAMES)}, got {precision!r}")
    return precision


def as_float_array(name: str, value) -> np.ndarray:
    """float32 and float64 arrays pass through uncopied; anything else numeric becomes float64."""
    if isinstance(value, np.ndarray) and value.dtype in (np.float32, np.float64):
        return value
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from err


def check_ray_bodies(model: mujoco.MjModel, bodyexclude, nray: int) -> np.ndarray | None:
    """A cast's per-ray ``bodyexclude``: None, or ``nray`` body ids of ``model`` (-1: none), as int32."""
    if bodyexclude is None:
        return None
    body = np.asarray(bodyexclude)
    if body.shape != (nray,) or not np.issubdtype(body.dtype, np.integer):
        raise ValueError(f"bodyexclude must be None or {nray} int body ids (one per ray), got "
                         f"shape {body.shape} dtype {body.dtype}")
    if body.size and not (body.min() >= -1 and body.max() < model.nbody):
        raise ValueError(f"bodyexclude must hold -1 or body ids in [0, {model.nbody - 1}]")
    return body.astype(np.int32)


def check_time(moving: bool, time, nray: int) -> np.ndarray | None:
    """A cast's per-ray ``time`` in [0, 1]: required after an update with two states (``moving``),
    refused otherwise."""
    if time is None:
        if moving:
            raise ValueError("time is required after update(data, end): one value in [0, 1] per ray")
        return None
    if not moving:
        raise ValueError("time needs two states: call update(data, end) first")
    tau = np.asarray(time, dtype=np.float64)
    if tau.shape != (nray,):
        raise ValueError(f"time must have shape ({nray},), one per ray, got {tau.shape}")
    if not np.all((tau >= 0) & (tau <= 1)):
        raise ValueError("time must lie in [0, 1] (0: data's state, 1: end's)")
    return tau


def check_image_width(image_width, nray: int, what: str) -> int:
    """An image's width in rays (``what`` names it): None (0) or a positive int dividing ``nray``."""
    if image_width is not None and (isinstance(image_width, bool) or not isinstance(image_width, (int, np.integer))
                                    or image_width <= 0 or nray % image_width):
        raise ValueError(f"{what} must be None or a positive int dividing the {nray} rays, got {image_width!r}")
    return int(image_width or 0)


def check_directions(vec: np.ndarray) -> None:
    """mj_ray aborts the process on |vec| < mjMINVAL: refuse such rays (and NaN/inf) with a
    ValueError naming the first."""
    norm = np.linalg.norm(vec.reshape(-1, 3), axis=1)
    bad = ~(np.isfinite(norm) & (norm >= mujoco.mjMINVAL))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"vec must be finite with length >= {mujoco.mjMINVAL}: {int(bad.sum())} ray(s) are not "
                         f"(first at flat index {k}: {vec.reshape(-1, 3)[k].tolist()})")
