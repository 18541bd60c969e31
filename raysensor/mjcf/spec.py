"""Writing declarations into an MjSpec: :func:`add_lidar` and :func:`add_depth_camera` add the ``<user>``
sensor and its ``raysensor:NAME`` text, checked as :func:`~raysensor.mjcf.attach` will read them."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from .. import effects as fx
from ..sensors import patterns
from .declare import naming, parse, ray_count
from .keys import EFFECTS, OUTPUT_DIMS, PATTERN_KEYS, PREFIX, effect_params, format_value, snake_case

_OBJ = mujoco.mjtObj
STAGES = {"pos": mujoco.mjtStage.mjSTAGE_POS, "vel": mujoco.mjtStage.mjSTAGE_VEL, "acc": mujoco.mjtStage.mjSTAGE_ACC}


def _effect_words(effects: Sequence) -> list[str]:
    """The text items of effect objects: each parameter that differs from the text's default."""
    words = []
    for e in effects:
        if isinstance(e, fx.MotionDistortion) or not isinstance(e, fx.EFFECT_TYPES):
            raise TypeError(f"effects: each must be one of {', '.join(EFFECTS)} (as raysensor.effects objects), "
                            f"got {e!r}")
        name = snake_case(type(e).__name__)
        changed = []
        for p, (_, default) in effect_params(type(e)).items():
            value = getattr(e, p)
            same = dict(value) == dict(default) if p == "reflectivity" else value == default
            if not same:
                changed.append(f"{name}.{p}={format_value(dict(value) if p == 'reflectivity' else value)}")
        words += changed or [name]
    return words


def _spinning_keys(pattern: patterns.Pattern) -> dict:
    """The text's keys for a :class:`~raysensor.patterns.Pattern` made by ``spinning`` (or a preset): its
    rings' elevations, samples and horizontal field of view, checked to rebuild it exactly."""
    samples = int(np.count_nonzero(pattern.ring == pattern.ring[0]))
    elevations = pattern.elevation[::samples].tolist()
    az = pattern.azimuth[:samples]
    fov = 360.0 if np.array_equal(az, -180.0 + 360.0 * np.arange(samples) / samples) else float(az[-1] - az[0])
    keys = dict(pattern="spinning", elevations=elevations, horizontal_samples=samples)
    if fov != 360.0:
        keys["horizontal_fov"] = fov
    try:
        rebuilt = patterns.spinning(elevations=elevations, horizontal_samples=samples, horizontal_fov=fov)
    except ValueError:
        rebuilt = None
    if rebuilt is None or len(rebuilt) != len(pattern) or not np.array_equal(rebuilt.directions, pattern.directions) \
            or np.any(pattern.origins):
        raise ValueError("pattern: the model file's text holds a preset or a spinning() pattern; this Pattern is "
                         "neither (build the Lidar in Python to cast custom rays)")
    return keys


def _add(spec: mujoco.MjSpec, name: str, kind: str, mount: tuple[str, str], effects: Sequence, noise: float,
         cutoff: float, needstage: str, keys: dict) -> mujoco.MjsSensor:
    if not isinstance(spec, mujoco.MjSpec):
        raise TypeError(f"spec must be a mujoco.MjSpec, got {type(spec).__name__}")
    if needstage not in STAGES:
        raise ValueError(f"needstage must be one of {list(STAGES)}, got {needstage!r}")
    where, objname = mount
    if isinstance(keys.get("pattern"), patterns.Pattern):
        given = [k for k in PATTERN_KEYS if keys.get(k) is not None]
        if given:
            raise ValueError(f"pattern: a Pattern object carries its own rays; drop {', '.join(given)}")
        keys = {**keys, **_spinning_keys(keys.pop("pattern"))}
    if "geomgroup" in keys and keys["geomgroup"] is not None:  # the Python API's 6 flags -> the text's groups
        keys["geomgroup"] = [g for g, on in enumerate(keys["geomgroup"]) if on]
    words = [kind] + [f"{k}={format_value(v)}" for k, v in keys.items() if v is not None] + _effect_words(effects)
    text = " ".join(words)
    kind, options, parsed, outputs = parse(text, name)
    found = {"site": spec.site, "camera": spec.camera, "body": spec.body}[where](objname)
    if found is None:
        raise ValueError(f"raysensor sensor {name!r}: the spec has no {where} {objname!r}")
    if spec.sensor(name) is not None or spec.text(PREFIX + name) is not None:
        raise ValueError(f"raysensor sensor {name!r}: the spec has a sensor or text of that name already")
    with naming(name):
        nray, returns = ray_count(kind, options, parsed, found.resolution if kind == "depth" and where == "camera"
                                  else (1, 1))
    objtype = {"site": _OBJ.mjOBJ_SITE, "camera": _OBJ.mjOBJ_CAMERA, "body": _OBJ.mjOBJ_BODY}[where]
    sensor = spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_USER, objtype=objtype, objname=objname,
                             needstage=STAGES[needstage], datatype=mujoco.mjtDataType.mjDATATYPE_REAL,
                             dim=nray * returns * sum(OUTPUT_DIMS[o] for o in outputs), noise=noise, cutoff=cutoff)
    spec.add_text(name=PREFIX + name, data=text)
    return sensor


def add_lidar(spec: mujoco.MjSpec, name: str, *, site: str | None = None, body: str | None = None,
              camera: str | None = None, effects: Sequence = (), noise: float = 0.0, cutoff: float = 0.0,
              needstage: str = "pos", **keys) -> mujoco.MjsSensor:
    """Declare a lidar in ``spec``: a ``<user>`` sensor on ``site``, ``body`` or ``camera`` (one of them)
    with the ``dim`` it needs, and its ``raysensor:NAME`` text. ``keys`` are the text's keys with
    Python values (``pattern="spinning", channels=16, vertical_fov=(-15, 15), pos=(0, 0, 0.3)``;
    ``geomgroup`` as the Python API's 6 flags); ``effects`` are :mod:`raysensor.effects` objects;
    ``noise`` (range noise, metres) and ``cutoff`` are the sensor's attributes; ``pattern`` may be a preset's
    name or a :class:`~raysensor.patterns.Pattern` from ``spinning`` or a preset. Returns the sensor."""
    mounts = [(k, v) for k, v in (("site", site), ("body", body), ("camera", camera)) if v is not None]
    if len(mounts) != 1:
        raise ValueError(f"add_lidar: give one of site=, body= or camera=, got {[k for k, _ in mounts] or 'none'}")
    return _add(spec, name, "lidar", mounts[0], effects, noise, cutoff, needstage, keys)


def add_depth_camera(spec: mujoco.MjSpec, name: str, *, camera: str | None = None, site: str | None = None,
                     body: str | None = None, effects: Sequence = (), noise: float = 0.0, cutoff: float = 0.0,
                     needstage: str = "pos", **keys) -> mujoco.MjsSensor:
    """Declare a depth camera on the spec's ``camera`` (its intrinsics; ``width``/``height`` default to
    its resolution), or on a ``site`` or ``body`` with intrinsics of its own (``fovy=``, or
    ``sensorsize=`` and ``focal=``; 320 x 240 by default), with the ``dim`` it needs; otherwise as
    :func:`add_lidar`."""
    mounts = [(k, v) for k, v in (("camera", camera), ("site", site), ("body", body)) if v is not None]
    if len(mounts) != 1:
        raise ValueError(f"add_depth_camera: give one of camera=, site= or body=, got "
                         f"{[k for k, _ in mounts] or 'none'}")
    return _add(spec, name, "depth", mounts[0], effects, noise, cutoff, needstage, keys)
