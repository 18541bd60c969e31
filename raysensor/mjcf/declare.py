"""Reading declarations: a sensor's text (:func:`parse`), the model's declared sensors checked against
their user sensors (:func:`declarations`), and the sensordata a sensor's result fills (:func:`values`)."""

from __future__ import annotations

import inspect
import typing
from dataclasses import dataclass

import mujoco
import numpy as np

from .. import effects as fx
from ..sensors import patterns
from ..sensors.camera import DepthCamera, DepthFrame, resolution_size
from ..sensors.lidar import Lidar, Scan
from .keys import (EFFECTS, FILLS, KEYS, KIND_MOUNTS, KIND_OUTPUTS, MOUNTS, OUTPUT_DIMS, PAIRS, PATTERN_KEYS, PATTERNS,
                   PREFIX, Parser, effect_params)

_USER = int(mujoco.mjtSensor.mjSENS_USER)
_REAL = int(mujoco.mjtDataType.mjDATATYPE_REAL)
_OBJ = mujoco.mjtObj


class DeclarationError(ValueError):
    """A sensor declaration in the model file that raysensor cannot build; the message names the sensor."""


def _fail(name: str, message: str) -> typing.NoReturn:
    raise DeclarationError(f"raysensor sensor {name!r}: {message}")


class naming:
    """``with naming(name):`` re-raises a ValueError or TypeError as a DeclarationError naming the sensor."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, err, tb) -> bool:
        if isinstance(err, (ValueError, TypeError)) and not isinstance(err, DeclarationError):
            _fail(self.name, str(err))
        return False


def _value(name: str, key: str, text: str, parser: Parser) -> object:
    try:
        return parser(text)
    except ValueError:
        _fail(name, f"{key}={text!r}: expected {parser.expects}")


def _effect(name: str, effect: str, word: str, args: dict) -> None:
    """Adds the parameters of one effect item (``effect``, ``effect=v,...``, ``effect.param=v``) to ``args``."""
    key, eq, value = word.partition("=")
    params = effect_params(EFFECTS[effect])
    _, dot, param = key.partition(".")
    if dot and param not in params:
        _fail(name, f"{effect} has no parameter {param!r}; its parameters: {', '.join(params)}")
    items = [(param, value)] if dot else list(zip(params, value.split(","))) if eq else []
    if eq and not dot and len(value.split(",")) > len(params):
        _fail(name, f"{word}: {effect} takes at most {len(params)} values ({', '.join(params)})")
    for p, v in items:
        if p in args:
            _fail(name, f"{effect}.{p} is given twice")
        if params[p][0] is PAIRS and not dot:
            _fail(name, f"{word}: give {p} by name, {effect}.{p}=...")
        args[p] = _value(name, f"{effect}.{p}", v, params[p][0])


def parse(text: str, name: str = "?") -> tuple[str, dict, tuple, tuple[str, ...]]:
    """A declaration's text -> (kind, options by key, effects, outputs). Effects are built here; in the
    text, RangeLimits' fills default to -1 (MuJoCo's no-return value). ``name`` names the sensor in errors."""
    words = text.split()
    if not words or words[0] not in KIND_MOUNTS:
        _fail(name, f"the text must start with the sensor's kind, one of {list(KIND_MOUNTS)}; got {text!r}")
    kind, options, effect_args = words[0], {}, {}
    for word in words[1:]:
        key, eq, value = word.partition("=")
        effect = key.partition(".")[0]
        if effect in EFFECTS:
            _effect(name, effect, word, effect_args.setdefault(effect, {}))
        elif effect == "motion_distortion":
            _fail(name, "motion_distortion needs the state at the end of the sweep, which the sensor callback does "
                        "not have: build the sensor in Python and call scan(data, end=...) or render(data, end=...)")
        elif key not in KEYS or kind not in KEYS[key].kinds:
            known = [k for k, v in KEYS.items() if kind in v.kinds] + list(EFFECTS)
            _fail(name, f"unknown key {key!r} for a {kind}; the known keys: {', '.join(known)}")
        elif not eq:
            _fail(name, f"{key} needs a value: {key}=...")
        elif key in options:
            _fail(name, f"{key} is given twice")
        else:
            options[key] = _value(name, key, value, KEYS[key].parse)
    effects = []
    for effect, args in effect_args.items():
        cls = EFFECTS[effect]
        defaults = {p: d for p, (_, d) in effect_params(cls).items() if cls is fx.RangeLimits and p in FILLS}
        with naming(name):
            try:
                effects.append(cls(**{**defaults, **args}))
            except TypeError as err:
                raise TypeError(f"{effect}: {err}; its parameters: {', '.join(effect_params(cls))}") from None
    outputs = options.pop("outputs", KIND_OUTPUTS[kind][:1])
    bad = [o for o in outputs if o not in KIND_OUTPUTS[kind]]
    if bad:
        _fail(name, f"a {kind} has no output {bad[0]!r}; its outputs: {', '.join(KIND_OUTPUTS[kind])}")
    if "intensity" in outputs and not any(isinstance(e, fx.Intensity) for e in effects):
        _fail(name, "the intensity output needs the intensity effect: add `intensity` to the text")
    return kind, options, tuple(effects), outputs


def _pattern(options: dict) -> patterns.Pattern:
    """The pattern the options choose, called with the pattern keys they give."""
    name = options.get("pattern", "vlp16")
    accepted = inspect.signature(PATTERNS[name]).parameters
    given = {k: options[k] for k in PATTERN_KEYS if k in options}
    wrong = [k for k in given if k not in accepted]
    if wrong:
        raise ValueError(f"{wrong[0]} does not apply to pattern={name} (its keys: "
                         f"{', '.join(k for k in accepted if k in PATTERN_KEYS)})")
    return PATTERNS[name](**given)


def ray_count(kind: str, options: dict, effects: tuple,
              resolution: tuple[int, int] | np.ndarray | None) -> tuple[int, int]:
    """(rays or pixels, returns per ray) of a declaration, from :func:`parse`'s kind, options and effects;
    ``resolution``: the camera's (a depth sensor; (1, 1), none declared, for one on a site or body; unused
    for a lidar)."""
    div = next((e for e in effects if isinstance(e, fx.BeamDivergence)), None)
    returns = div.max_returns if div is not None and div.mode == "all" else 1
    if kind == "lidar":
        return len(_pattern(options)), returns
    width, height = resolution_size(resolution, options.get("width"), options.get("height"))
    return width * height, returns


@dataclass(frozen=True)
class Declaration:
    """One declared sensor: its user sensor (``sensor_id``; ``adr``, ``dim`` and ``stage`` in sensordata),
    its text and what that configures. ``nray`` rays or pixels x ``returns`` x the outputs' sizes = ``dim``."""

    name: str
    sensor_id: int
    kind: str
    text: str
    mount: tuple[str, int]  # (site | camera | body, object id)
    options: dict
    effects: tuple
    outputs: tuple[str, ...]
    adr: int
    dim: int
    stage: int
    nray: int
    returns: int
    interval: tuple[float, float] = (0.0, 0.0)  # (period, phase) in seconds; period 0: every call

    def make(self, model: mujoco.MjModel, device: str = "cpu") -> Lidar | DepthCamera:
        """The configured :class:`~raysensor.Lidar` or :class:`~raysensor.DepthCamera`."""
        where, obj = self.mount
        opt = self.options
        with naming(self.name):
            common = dict(pos=opt.get("pos"), quat=opt.get("quat"), geomgroup=opt.get("geomgroup"),
                          flg_static=opt.get("flg_static", True), bodyexclude=opt.get("bodyexclude", "auto"),
                          subtree=opt.get("subtree"), geomexclude=opt.get("geomexclude", ()),
                          min_range=opt.get("min_range"), effects=list(self.effects),
                          seed=opt["seed"], precision=opt.get("precision", "float32"), device=device)
            if self.kind == "lidar":
                return Lidar(model, pattern=_pattern(opt), alignment=opt.get("alignment", "site"), **{where: obj},
                             **common)
            lens = {k: opt[k] for k in ("fovy", "sensorsize", "focal", "principal") if k in opt}
            camera = obj if where == "camera" else None
            mount = {} if where == "camera" else {where: obj}
            return DepthCamera(model, camera, opt.get("width"), opt.get("height"),
                               supersample=opt.get("supersample", 1), **mount, **lens, **common)


def _texts(model: mujoco.MjModel) -> dict[str, str]:
    """The model's raysensor texts: sensor name -> text."""
    found = {}
    for i in range(model.ntext):
        name = mujoco.mj_id2name(model, _OBJ.mjOBJ_TEXT, i) or ""
        if name.startswith(PREFIX):
            adr, size = int(model.text_adr[i]), int(model.text_size[i])
            found[name[len(PREFIX):]] = bytes(model.text_data[adr:adr + size]).rstrip(b"\0").decode()
    return found


def _declare(model: mujoco.MjModel, name: str, text: str) -> Declaration:
    s = mujoco.mj_name2id(model, _OBJ.mjOBJ_SENSOR, name)
    if s < 0:
        users = [mujoco.mj_id2name(model, _OBJ.mjOBJ_SENSOR, i) for i in range(model.nsensor)
                 if model.sensor_type[i] == _USER]
        _fail(name, f"the text {PREFIX + name!r} has no <user name={name!r}> sensor (the model's user sensors: "
                    f"{users})")
    if model.sensor_type[s] != _USER:
        _fail(name, f"must be a <user> sensor, not {mujoco.mjtSensor(model.sensor_type[s]).name}")
    kind, options, effects, outputs = parse(text, name)
    objtype = int(model.sensor_objtype[s])
    if MOUNTS.get(objtype) not in KIND_MOUNTS[kind]:
        what = mujoco.mjtObj(objtype).name.removeprefix("mjOBJ_").lower()
        _fail(name, f"a {kind} mounts on objtype {' or '.join(map(repr, KIND_MOUNTS[kind]))}, not {what!r} "
                    "(body: its body frame)")
    if model.sensor_datatype[s] != _REAL:
        _fail(name, "datatype must be 'real' (a miss reads -1)")
    if model.sensor_noise[s] > 0:
        if any(isinstance(e, fx.RangeNoise) for e in effects):
            _fail(name, "range noise is declared twice: by the sensor's noise attribute and by range_noise")
        effects = (*effects, fx.RangeNoise(s0=float(model.sensor_noise[s])))
    options.setdefault("seed", s)
    obj = int(model.sensor_objid[s])
    with naming(name):
        on_camera = MOUNTS[objtype] == "camera"
        lens = [k for k in ("fovy", "sensorsize", "focal", "principal") if k in options]
        if kind == "depth" and on_camera and lens:
            raise ValueError(f"{', '.join(lens)}: a depth sensor on a camera has the camera's intrinsics")
        nray, returns = ray_count(kind, options, effects,
                                  (model.cam_resolution[obj] if on_camera else (1, 1)) if kind == "depth" else None)
    per_ray = sum(OUTPUT_DIMS[o] for o in outputs)
    dim = nray * returns * per_ray
    if model.sensor_dim[s] != dim:
        rays = f"{nray} {'rays' if kind == 'lidar' else 'pixels'}" + (f" x {returns} returns" if returns > 1 else "")
        _fail(name, f"dim is {int(model.sensor_dim[s])}; it must be {dim} = {rays} x {per_ray} ({', '.join(outputs)})")
    interval = options.pop("interval", (0.0, 0.0))
    own = tuple(float(v) for v in getattr(model, "sensor_interval", np.zeros((model.nsensor, 2)))[s])
    if own[0] > 0:
        if interval[0] > 0:
            _fail(name, "interval is given twice: by the sensor's interval attribute and by the text")
        interval = own
    return Declaration(name, s, kind, text, (MOUNTS[objtype], obj), options, effects, outputs, int(model.sensor_adr[s]),
                       dim, int(model.sensor_needstage[s]), nray, returns, interval)


def declarations(model: mujoco.MjModel) -> dict[str, Declaration]:
    """Every raysensor sensor ``model`` declares, by name in sensor order, each checked: its
    ``raysensor:NAME`` text has a ``<user>`` sensor NAME of datatype real on an object that can carry
    it, known keys and values, and the ``dim`` its rays and outputs need. A bad one raises
    :class:`DeclarationError` (a ValueError) naming the sensor."""
    if not isinstance(model, mujoco.MjModel):
        raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
    found = [_declare(model, name, text) for name, text in _texts(model).items()]
    return {d.name: d for d in sorted(found, key=lambda d: d.sensor_id)}


def values(declaration: Declaration, result: Scan | DepthFrame) -> np.ndarray:
    """A declared sensor's sensordata (``dim``,) from its Scan or DepthFrame: per ray or pixel (and per
    return), its outputs in order. range and depth: -1 where there is no return (or RangeLimits' fills
    where the text declares it), geomid -1, normal and point 0, status the Status code."""
    status = result.status
    hit = result.geomid >= 0 if status is None else status == fx.Status.HIT
    limits = any(isinstance(e, fx.RangeLimits) for e in declaration.effects)
    fields = []
    for name in declaration.outputs:
        if name in ("range", "depth"):
            value = getattr(result, name)
            fields.append(value if limits else np.where(hit, value, -1.0))
        elif name == "point":
            point = result.points_world if declaration.kind == "lidar" else result.points
            fields.append(np.where(hit[..., None], point, 0.0))
        elif name == "status":
            fields.append(np.where(hit, fx.Status.HIT, fx.Status.NO_RETURN) if status is None else status)
        else:
            fields.append(getattr(result, name))
    if len(fields) == 1:
        return np.asarray(fields[0], np.float64).ravel()
    return np.concatenate([np.asarray(f, np.float64).reshape(hit.size, -1) for f in fields], axis=1).ravel()
