"""Sensors declared in the model file and filled in by ``mj_step`` / ``mj_forward``: raysensor's lidars
and depth cameras as MuJoCo user sensors.

A declared sensor is a ``<user>`` sensor and a ``<custom><text name="raysensor:NAME" data="..."/>``
whose data is ``lidar`` or ``depth`` followed by ``key=value`` items (:data:`KEYS`) and effects, named
as their :mod:`raysensor.effects` class in snake_case (:data:`EFFECTS`): ``dropout=0.02`` is
``Dropout(0.02)`` (values in the class's parameter order), ``range_noise.s1=0.001`` names a
parameter, a bare ``intensity`` takes the defaults. :func:`attach` builds the sensors and installs
MuJoCo's sensor callback, which writes each sensor's values (:func:`values`) into its ``sensordata``.

The callback is a native (ctypes) function. It hands a call to the Python bindings, which find the
``MjModel`` and ``MjData`` objects, only for an attached model (or, for a Python callback set before,
a model and data that Python wraps) and ignores the rest. So compiling a model with user sensors while
sensors are attached works: MuJoCo's compiler calls the callback with a model that Python has not
wrapped yet, which a plain Python callback turns into "engine error: Python exception raised".
"""

from __future__ import annotations

import _thread
import builtins
import ctypes
import dataclasses
import functools
import glob
import inspect
import os
import threading
import typing
import warnings
import weakref
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from . import effects as fx
from .sensors import patterns
from .sensors.camera import DepthCamera, DepthFrame, resolution_size
from .sensors.lidar import Lidar, Scan

PREFIX = "raysensor:"
_USER = int(mujoco.mjtSensor.mjSENS_USER)
_REAL = int(mujoco.mjtDataType.mjDATATYPE_REAL)
_OBJ = mujoco.mjtObj
# a declared sensor's objtype -> where it mounts (a body by its body frame, xpos/xmat, for body and xbody)
MOUNTS = {int(_OBJ.mjOBJ_SITE): "site", int(_OBJ.mjOBJ_CAMERA): "camera", int(_OBJ.mjOBJ_BODY): "body",
          int(_OBJ.mjOBJ_XBODY): "body"}
KIND_MOUNTS = {"lidar": ("site", "camera", "body"), "depth": ("camera", "site", "body")}
PATTERNS = {"vlp16": patterns.vlp16, "hdl32e": patterns.hdl32e, "os1": patterns.os1, "spinning": patterns.spinning,
            "grid": patterns.grid, "rosette": patterns.rosette, "mid360_style": patterns.mid360_style,
            "csv": patterns.from_csv, **{name: functools.partial(patterns.livox, name) for name in patterns.LIVOX}}
LABELS = ("bodyid", "matid", "group")
OUTPUT_DIMS = {"range": 1, "depth": 1, "geomid": 1, "normal": 3, "point": 3, "status": 1, "intensity": 1,
               **{n: 1 for n in LABELS}}
KIND_OUTPUTS = {"lidar": ("range", "geomid", "normal", "point", "status", "intensity", *LABELS),
                "depth": ("depth", "range", "geomid", "normal", "point", "status", "intensity", *LABELS)}
STAGES = {"pos": mujoco.mjtStage.mjSTAGE_POS, "vel": mujoco.mjtStage.mjSTAGE_VEL, "acc": mujoco.mjtStage.mjSTAGE_ACC}

# ---------------------------------------------------------------- the text's values


@dataclass(frozen=True)
class Parser:
    """Reads one value of the text; ``expects`` says what it takes (for the error)."""

    read: Callable[[str], object]
    expects: str

    def __call__(self, text: str) -> object:
        return self.read(text)


def _words(text: str) -> list[str]:
    return [w for w in text.split(",") if w]


def _floats(n: int | None) -> Parser:
    def read(text: str) -> tuple[float, ...]:
        values = tuple(float(w) for w in _words(text))
        if not values or n is not None and len(values) != n:
            raise ValueError
        return values
    return Parser(read, f"{n} comma-separated numbers" if n else "comma-separated numbers")


def _choice(options: Sequence[str]) -> Parser:
    def read(text: str) -> str:
        if text not in options:
            raise ValueError
        return text
    return Parser(read, "one of " + ", ".join(options))


def _bool(text: str) -> bool:
    words = {"true": True, "1": True, "false": False, "0": False}
    if text.lower() not in words:
        raise ValueError
    return words[text.lower()]


def _groups(text: str) -> tuple[int, ...]:
    groups = [int(w) for w in _words(text)]
    if not groups or any(not 0 <= g <= 5 for g in groups):
        raise ValueError
    return tuple(int(g in groups) for g in range(6))


def _outputs(text: str) -> tuple[str, ...]:
    names = tuple(_words(text))
    if not names or any(n not in OUTPUT_DIMS for n in names) or len(set(names)) < len(names):
        raise ValueError
    return names


def _pairs(text: str) -> dict:
    if text == "material":
        return {}
    items = [w.rsplit(":", 1) for w in _words(text)]
    if not items or any(len(i) != 2 for i in items):
        raise ValueError
    return {(int(k) if k.isdigit() else k): float(v) for k, v in items}


def _name_or_id(text: str) -> str | int:
    return int(text) if text.lstrip("-").isdigit() else text


def _names(text: str) -> tuple[str | int, ...]:
    names = tuple(_name_or_id(w) for w in _words(text))
    if not names:
        raise ValueError
    return names


def _bodies(text: str) -> str | int | tuple[str | int, ...]:
    return text if text == "auto" else -1 if text == "-1" else _names(text)


def _interval(text: str) -> tuple[float, float]:
    values = tuple(float(w) for w in _words(text))
    if len(values) not in (1, 2):
        raise ValueError
    period, phase = values if len(values) == 2 else (values[0], 0.0)
    if not (period > 0 and -period < phase <= 0):
        raise ValueError
    return period, phase


def _fov(text: str) -> float | tuple[float, float]:
    values = _floats(None)(text)
    if len(values) > 2:
        raise ValueError
    return values[0] if len(values) == 1 else values


INT, FLOAT, BOOL = Parser(int, "an integer"), Parser(float, "a number"), Parser(_bool, "true or false")
PAIRS = Parser(_pairs, "geom:value pairs, e.g. floor:0.3,wall:0.8, or material")


@dataclass(frozen=True)
class Key:
    """A text key: the sensor kinds it applies to, its parser, default and meaning (the table in docs/mjcf.md)."""

    kinds: tuple[str, ...]
    parse: Parser
    default: str
    meaning: str


_BOTH = ("lidar", "depth")
KEYS: dict[str, Key] = {
    "pattern": Key(("lidar",), _choice(tuple(PATTERNS)), "vlp16",
                   "a preset or pattern of `raysensor.patterns`; the keys below are its arguments"),
    "channels": Key(("lidar",), INT, "the pattern's", "rings (`spinning`, `os1`)"),
    "vertical_fov": Key(("lidar",), _floats(2), "-15,15", "lowest,highest ring in degrees (`spinning`)"),
    "elevations": Key(("lidar",), _floats(None), "-", "each ring's angle in degrees, instead of `channels` and "
                      "`vertical_fov` (`spinning`)"),
    "horizontal_samples": Key(("lidar",), INT, "the pattern's", "azimuths per ring (`spinning` and the presets)"),
    "horizontal_fov": Key(("lidar",), FLOAT, "360", "degrees (`spinning`)"),
    "resolution": Key(("lidar",), FLOAT, "0.1", "spacing in metres (`grid`)"),
    "size": Key(("lidar",), _floats(2), "1.6,1.0", "length,width in metres (`grid`)"),
    "direction": Key(("lidar",), _floats(3), "0,0,-1", "the rays' direction (`grid`)"),
    "fov": Key(("lidar",), Parser(_fov, "one or two angles"), "38.4", "field of view in degrees, one or "
               "horizontal,vertical (`rosette`)"),
    "points_per_second": Key(("lidar",), FLOAT, "the pattern's", "point rate (`rosette`, `mid360_style`)"),
    "frame_rate": Key(("lidar",), FLOAT, "10", "frames per second (`rosette`, `mid360_style`, `csv`, the Livox "
                      "presets)"),
    "prism_rates": Key(("lidar",), _floats(2), "121.7,-75.2", "the two prisms' rates in Hz (`rosette`)"),
    "elevation_range": Key(("lidar",), _floats(2), "-7,52", "lowest,highest elevation in degrees (`mid360_style`)"),
    "lasers": Key(("lidar",), INT, "4", "beams (`mid360_style`)"),
    "spin_rate": Key(("lidar",), FLOAT, "10", "head rate in Hz (`mid360_style`)"),
    "nod_rate": Key(("lidar",), FLOAT, "173.3", "elevation sweep rate in Hz (`mid360_style`)"),
    "path": Key(("lidar",), Parser(str, "a file path"), "-", "a time,azimuth,zenith file, relative to the working "
                "directory (`csv`)"),
    "rays_per_frame": Key(("lidar",), INT, "rows per frame", "rays per frame (`csv`)"),
    "alignment": Key(("lidar",), _choice(("site", "yaw", "world")), "site", "the frame the pattern turns with"),
    "width": Key(("depth",), INT, "the camera's resolution, or 320", "image width in pixels"),
    "height": Key(("depth",), INT, "the camera's resolution, or 240", "image height in pixels"),
    "fovy": Key(("depth",), FLOAT, "45", "on a site or body: the vertical field of view in degrees"),
    "sensorsize": Key(("depth",), _floats(2), "-", "on a site or body: sensor size x,y (length units), with focal"),
    "focal": Key(("depth",), _floats(2), "-", "on a site or body: focal length x,y (length units)"),
    "principal": Key(("depth",), _floats(2), "0,0", "on a site or body: principal point offset x,y from the image "
                     "centre (length units)"),
    "supersample": Key(("depth",), INT, "1", "k x k rays per pixel, the nearest kept"),
    "pos": Key(_BOTH, _floats(3), "0,0,0", "offset in the object's frame (metres)"),
    "quat": Key(_BOTH, _floats(4), "1,0,0,0", "orientation in the object's frame (w,x,y,z)"),
    "outputs": Key(_BOTH, Parser(_outputs, "comma-separated outputs, each once"), "range / depth",
                   "per ray or pixel, in the order given: " + ", ".join(OUTPUT_DIMS)
                   + " (lidar: no depth; normal and point: 3 values, world frame)"),
    "geomgroup": Key(_BOTH, Parser(_groups, "geom groups 0-5, e.g. 0,1,2"), "every group",
                     "the geom groups the rays see"),
    "flg_static": Key(_BOTH, BOOL, "true", "see geoms welded to the world (mj_ray's flg_static)"),
    "bodyexclude": Key(_BOTH, Parser(_bodies, "auto, -1 or bodies (names or ids), e.g. base,arm"), "auto",
                       "the bodies whose geoms the rays skip: auto (the geoms the sensor sits inside), -1 (none), "
                       "or bodies"),
    "subtree": Key(_BOTH, Parser(_name_or_id, "a body name or id"), "-", "a body whose geoms, and its descendants', "
                   "the rays skip (a whole robot)"),
    "geomexclude": Key(_BOTH, Parser(_names, "geoms (names or ids), e.g. lens,mount"), "-", "geoms the rays skip"),
    "min_range": Key(_BOTH, FLOAT, "0", "hits nearer than this (metres) read as no return"),
    "interval": Key(_BOTH, Parser(_interval, "period[,phase] in seconds, period > 0, -period < phase <= 0"), "-",
                    "cast only every period seconds, holding the values between (MuJoCo's sensor interval; the "
                    "sensor's own interval attribute, set with MjSpec, works too)"),
    "seed": Key(_BOTH, INT, "the sensor's id", "the effects' random seed"),
    "precision": Key(_BOTH, _choice(("float32", "float64")), "float32", "the cast's precision"),
}
PATTERN_KEYS = ("channels", "vertical_fov", "elevations", "horizontal_samples", "horizontal_fov", "resolution", "size",
                "direction", "fov", "points_per_second", "frame_rate", "prism_rates", "elevation_range", "lasers",
                "spin_rate", "nod_rate", "path", "rays_per_frame")


def _snake(name: str) -> str:
    return "".join("_" + c.lower() if c.isupper() and i else c.lower() for i, c in enumerate(name))


# the effects by the snake_case name of their class (MotionDistortion needs two states: not declarable)
EFFECTS: dict[str, type] = {_snake(t.__name__): t for t in fx.EFFECT_TYPES}
_FILLS = ("no_return", "beyond_max", "too_near", "dropped")  # RangeLimits' fills: -1 in the text by default


def effect_params(effect: type) -> dict[str, tuple[Parser, object]]:
    """An effect class's parameters in order: name -> (parser, the text's default or dataclasses.MISSING)."""
    params = {}
    for f in dataclasses.fields(effect):
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        if effect is fx.RangeLimits and f.name in _FILLS:
            default = -1.0
        mapping = Mapping in (typing.get_origin(f.type), *map(typing.get_origin, typing.get_args(f.type)))
        parser = PAIRS if mapping else {bool: BOOL, int: INT, float: FLOAT}.get(f.type, Parser(str, "a word"))
        if mapping and default == "material":  # Intensity's: the same as no overrides
            default = {}
        params[f.name] = (parser, default)
    return params



def key_table() -> str:
    """The text's keys and effects as two Markdown tables (those in docs/mjcf.md)."""
    rows = ["| key | for | default | meaning |", "|---|---|---|---|"]
    rows += [f"| `{k}` | {' '.join(key.kinds)} | {key.default} | {key.meaning} |" for k, key in KEYS.items()]
    rows += ["", "| effect | class | parameters in order (default) |", "|---|---|---|"]
    for name, cls in EFFECTS.items():
        params = ", ".join(p if d is dataclasses.MISSING else f"{p} ({_format(d) if d != {} else '{}'})"
                           for p, (_, d) in effect_params(cls).items())
        rows.append(f"| `{name}` | `{cls.__name__}` | {params} |")
    return "\n".join(rows)


# ---------------------------------------------------------------- declarations


class DeclarationError(ValueError):
    """A sensor declaration in the model file that raysensor cannot build; the message names the sensor."""


def _fail(name: str, message: str) -> typing.NoReturn:
    raise DeclarationError(f"raysensor sensor {name!r}: {message}")


class _naming:
    """Re-raises a ValueError or TypeError as a DeclarationError naming the sensor."""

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
        defaults = {p: d for p, (_, d) in effect_params(cls).items() if cls is fx.RangeLimits and p in _FILLS}
        with _naming(name):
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


def _rays(kind: str, options: dict, effects: tuple, resolution) -> tuple[int, int]:
    """(rays or pixels, returns per ray) of a declaration; ``resolution``: the camera's (a depth sensor;
    (1, 1), none declared, for one on a site or body)."""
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
        with _naming(self.name):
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
    with _naming(name):
        on_camera = MOUNTS[objtype] == "camera"
        lens = [k for k in ("fovy", "sensorsize", "focal", "principal") if k in options]
        if kind == "depth" and on_camera and lens:
            raise ValueError(f"{', '.join(lens)}: a depth sensor on a camera has the camera's intrinsics")
        nray, returns = _rays(kind, options, effects,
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


def step_of(model: mujoco.MjModel, data: mujoco.MjData) -> int:
    """The step that keys an attached sensor's random draws (its ``frame``): ``round(data.time /
    timestep)``, so ``mj_forward`` and ``mj_step`` from one state draw alike and a reset replays."""
    dt = float(model.opt.timestep)
    return int(round(data.time / dt)) % 2**31 if dt > 0 else 0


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


# ---------------------------------------------------------------- the callback

_SENSOR_FN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)  # mjfSensor
_LOOKUP_FN = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p)  # the bindings' raw pointer -> wrapper lookup


def _warn(message: str) -> None:
    """A RuntimeWarning from inside the callback, which must not raise (not even a warning made an error)."""
    try:
        warnings.warn(message, RuntimeWarning, stacklevel=2)
    except BaseException:  # noqa: BLE001 - an exception here would end the process
        pass


class _Hook:
    """raysensor's mjcb_sensor: installed while any model is attached, the callback set before restored
    when the last one is detached."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.attached: dict[int, AttachedSensors] = {}  # by the address of the model's mjModel
        self.native = _SENSOR_FN(self._native)
        self.previous = self.previous_native = self.previous_python = None
        self.slot = self.trampoline = self.wrapped_model = self.wrapped_data = None

    def _native(self, m: int, d: int, stage: int) -> None:
        """MuJoCo calls this with raw pointers. Calls for an attached model (or any Python-wrapped model
        when a Python callback was set before) go to the bindings' trampoline, which calls _python with
        the wrappers; others, such as the compiler's model, are left alone."""
        if m in self.attached or self.previous_python is not None:
            if self.wrapped_data(d) and (m in self.attached or self.wrapped_model(m)):
                self.trampoline(m, d, stage)
        if self.previous_native is not None:
            self.previous_native(m, d, stage)

    def _python(self, model: mujoco.MjModel, data: mujoco.MjData, stage: int) -> None:
        # the bindings turn an exception here into mju_error, which would unwind through ctypes: none leaves
        try:
            handle = self.attached.get(model._address)
            if handle is not None:
                handle._fill(data, stage)
            if self.previous_python is not None:
                try:
                    self.previous_python(model, data, stage)
                except Exception as err:  # noqa: BLE001
                    _warn(f"the mjcb_sensor callback set before raysensor.attach raised {type(err).__name__}: {err} "
                          "(while raysensor is attached, it cannot stop mj_step)")
        except KeyboardInterrupt:
            _thread.interrupt_main()  # raised again once mj_step returns
        except BaseException as err:  # noqa: BLE001
            _warn(f"raysensor's sensor callback failed: {type(err).__name__}: {err}")

    def _install(self) -> None:
        folder = os.path.dirname(mujoco.__file__)
        paths = [p for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")
                 for p in sorted(glob.glob(os.path.join(folder, pattern)))]
        if not paths:
            raise RuntimeError(f"raysensor.attach: cannot find the MuJoCo library in {folder}")
        self.slot = ctypes.c_void_p.in_dll(ctypes.CDLL(paths[0]), "mjcb_sensor")
        lookup = {name: _LOOKUP_FN(getattr(builtins, f"__MUJOCO_STRUCTS_MJ{name}WRAPPER_LOOKUP", 0))
                  for name in ("MODEL", "DATA")}
        self.wrapped_model, self.wrapped_data = lookup["MODEL"], lookup["DATA"]
        self.previous = mujoco.get_mjcb_sensor()
        native = isinstance(self.previous, ctypes._CFuncPtr)
        self.previous_native = _SENSOR_FN(ctypes.cast(self.previous, ctypes.c_void_p).value) if native else None
        self.previous_python = self.previous if self.previous is not None and not native else None
        mujoco.set_mjcb_sensor(self._python)  # the bindings point mjcb_sensor at their trampoline to _python
        if not self.slot.value or not self.wrapped_model or not self.wrapped_data:
            mujoco.set_mjcb_sensor(self.previous)
            raise RuntimeError(f"raysensor.attach: this mujoco {mujoco.__version__} build does not expose mjcb_sensor "
                               "and its wrapper lookups as raysensor expects")
        self.trampoline = _SENSOR_FN(self.slot.value)
        self.slot.value = ctypes.cast(self.native, ctypes.c_void_p).value

    def _uninstall(self) -> None:
        if self.slot.value == ctypes.cast(self.native, ctypes.c_void_p).value:
            mujoco.set_mjcb_sensor(self.previous)
        else:
            _warn("mujoco's mjcb_sensor was replaced while raysensor sensors were attached; it is left as it is")
        self.previous = self.previous_native = self.previous_python = None

    def attach(self, handle: AttachedSensors) -> None:
        with self.lock:
            if handle.model._address in self.attached:
                raise ValueError("this model is attached already: detach its sensors first (or use that handle)")
            if not self.attached:
                self._install()
            self.attached[handle.model._address] = handle

    def detach(self, handle: AttachedSensors) -> bool:
        with self.lock:
            if self.attached.get(handle.model._address) is not handle:
                return False
            del self.attached[handle.model._address]
            if not self.attached:
                self._uninstall()
            return True


_HOOK = _Hook()


class AttachedSensors(Mapping):
    """The sensors of one attached model, by name (the configured :class:`~raysensor.Lidar` or
    :class:`~raysensor.DepthCamera`); made by :func:`attach`. ``declarations[name]`` is what the model
    declared. Use it as a context manager, or call :meth:`detach`.

    Each sensor's random draws are keyed by its seed, the world (:meth:`set_world`; 0 by default) and
    the step (:func:`step_of`). ``errors`` holds, by sensor name, the last error a sensor raised inside
    the callback while it still fails (its slots then read NaN; a RuntimeWarning says so the first
    time). A sensor with an interval casts only when it is due and holds its values between (see
    :meth:`_due`).
    """

    def __init__(self, model: mujoco.MjModel, declared: dict[str, Declaration], device: str) -> None:
        self.model = model
        self.declarations = declared
        self._sensors = {name: d.make(model, device) for name, d in declared.items()}
        # per stage, the sensors by the Scene they cast with (same filters: one launch for them all)
        self._stages: dict[int, dict[tuple, list[tuple[Declaration, Lidar | DepthCamera]]]] = {}
        for name, d in declared.items():
            sensor = self._sensors[name]
            self._stages.setdefault(d.stage, {}).setdefault(_scene_key(sensor.scene), []).append((d, sensor))
        self._worlds: dict[int, tuple[weakref.ref, int]] = {}
        self._rates: dict[int, tuple[weakref.ref, dict[str, list]]] = {}  # per MjData, see _due
        self._lock = threading.Lock()
        self.errors: dict[str, str] = {}
        self._warned: set[str] = set()

    def __getitem__(self, name: str) -> Lidar | DepthCamera:
        if name not in self._sensors:
            raise KeyError(f"no declared raysensor sensor {name!r}; the model's: {list(self._sensors)}")
        return self._sensors[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._sensors)

    def __len__(self) -> int:
        return len(self._sensors)

    def __repr__(self) -> str:
        return f"<raysensor sensors {list(self._sensors)}{' (detached)' if not self.attached else ''}>"

    @property
    def attached(self) -> bool:
        """True while this handle's sensors fill the model's sensordata (until :meth:`detach`)."""
        return _HOOK.attached.get(self.model._address) is self

    def set_world(self, data: mujoco.MjData, index: int) -> None:
        """Key ``data``'s random draws by world ``index`` (int >= 0), as a sensor's ``world=`` does, so
        that many MjData stepped side by side draw independent noise."""
        if not isinstance(data, mujoco.MjData) or data.model is not self.model:
            raise ValueError("set_world: data must be a mujoco.MjData of the attached model")
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)) or not 0 <= index < 2**31:
            raise ValueError(f"set_world: index must be an int in [0, 2**31), got {index!r}")
        self._worlds[data._address] = (weakref.ref(data), int(index))

    def _fill(self, data: mujoco.MjData, stage: int) -> None:
        """The callback's work for one stage: cast this stage's sensors that are due (see
        :meth:`_due`) and write their values; the others' held values are written back. Sensors that
        cast with the same filters are cast in one launch (:meth:`raysensor.Scene.cast_frames`), each
        about its own origin, so each reads what it would alone; a sensor with MotionDistortion or
        per-ray origins casts on its own."""
        groups = self._stages.get(stage)
        if not groups:
            return
        entry = self._worlds.get(data._address)
        world = entry[1] if entry is not None and entry[0]() is data else 0
        with self._lock:  # the sensors' frame counters are set per call
            step = step_of(self.model, data)
            held = []  # (declaration, rate state) of the due sensors with an interval
            for entries in groups.values():
                parts: dict[tuple, list] = {}  # by the geoms they skip: (declaration, (frame, effects, finish))
                for d, sensor in entries:
                    if d.interval[0] > 0:
                        rate = self._due(d, data)
                        if rate is None:
                            continue
                        held.append((d, rate))
                    try:
                        sensor.frame = step
                        part = sensor.frame_cast(data, world)  # None: the frame counter left as set
                        if part is None:
                            result = sensor.scan(data, world=world) if d.kind == "lidar" else \
                                sensor.render(data, world=world)
                            self._write(d, data, values(d, result))
                        else:
                            parts.setdefault(part[3], []).append((d, part[:3]))
                    except Exception as err:  # noqa: BLE001 - the callback cannot raise: NaN and a warning
                        self._failed(d, data, err)
                scene = entries[0][1].scene
                for skip, cast in parts.items():
                    self._cast_together(scene, data, skip, cast)
            for d, rate in held:
                rate[1] = data.sensordata[d.adr:d.adr + d.dim].copy()

    def _due(self, d: Declaration, data: mujoco.MjData) -> list | None:
        """For a sensor with an interval (period, phase): its rate state ``[tick, held values, time]`` in
        ``data`` when it is due, advanced by one period; else None, its held values written back.

        MuJoCo's rule for its own sensors (4.1): the last tick starts at ``phase`` (``-period`` for phase
        0, so the first cast is at time 0); a sensor is due when ``tick + period <= time``, and each due
        call advances ``tick`` by exactly one period. Between ticks the values cast last are held (zeros
        before the first). MuJoCo advances the tick in mj_step only; here a due mj_forward or mj_inverse
        advances it too (the next mj_step at that time holds what it cast). Time going back (a reset)
        starts the state anew, as mj_resetData does for MuJoCo's own."""
        period, phase = d.interval
        states = self._rates.get(data._address)
        if states is None or states[0]() is not data:
            states = self._rates[data._address] = (weakref.ref(data), {})
        rate = states[1].get(d.name)
        if rate is None or data.time < rate[2]:
            rate = states[1][d.name] = [phase if phase < 0 else -period, np.zeros(d.dim), data.time]
        rate[2] = data.time
        if rate[0] + period <= data.time:
            rate[0] += period
            return rate
        data.sensordata[d.adr:d.adr + d.dim] = rate[1]
        return None

    def _write(self, d: Declaration, data: mujoco.MjData, value: np.ndarray) -> None:
        data.sensordata[d.adr:d.adr + d.dim] = value
        self.errors.pop(d.name, None)  # recovered

    def _cast_together(self, scene, data: mujoco.MjData, skip: tuple[int, ...], parts: list) -> None:
        """Cast the frames of sensors that skip the same geoms in one launch and write their values."""
        try:
            hits = scene.cast_frames([frame for _, (frame, _, _) in parts],
                                     effects=[effects for _, (_, effects, _) in parts],
                                     poses=scene.posed(data, geomexclude=skip))
        except Exception as err:  # noqa: BLE001
            for d, _ in parts:
                self._failed(d, data, err)
            return
        for (d, (_, _, finish)), h in zip(parts, hits):
            try:
                self._write(d, data, values(d, finish(h)))
            except Exception as err:  # noqa: BLE001
                self._failed(d, data, err)

    def _failed(self, d: Declaration, data: mujoco.MjData, err: Exception) -> None:
        """A sensor that failed in the callback reads NaN, warns once and leaves its message in errors
        (until it reads values again)."""
        data.sensordata[d.adr:d.adr + d.dim] = np.nan
        if d.name not in self._warned:
            self._warned.add(d.name)
            _warn(f"raysensor sensor {d.name!r} failed at t={data.time:g}: {err}; its sensordata reads NaN")
        self.errors[d.name] = str(err)

    def detach(self) -> None:
        """Stop filling this model's sensors; the last detach restores the callback set before attach."""
        _HOOK.detach(self)

    def __enter__(self) -> AttachedSensors:
        return self

    def __exit__(self, *exc) -> None:
        self.detach()


def _scene_key(scene) -> tuple:
    """What makes two sensors' Scenes cast alike: their filters, precision, device and method."""
    kw = scene._init_kwargs
    group = None if kw["geomgroup"] is None else tuple(np.asarray(kw["geomgroup"]).tolist())
    return (group, kw["flg_static"], kw["bodyexclude"], kw["precision"], kw["device"], kw["method"])


def attach(model: mujoco.MjModel, *, device: str = "cpu") -> AttachedSensors:
    """Build every raysensor sensor ``model`` declares (see :func:`declarations`) and have ``mj_step`` and
    ``mj_forward`` fill their ``sensordata``, for every MjData of this model, until :meth:`detach`.

    Several models can be attached at once. While any is, raysensor's callback is MuJoCo's
    ``mjcb_sensor``: a Python callback set before is still called (but its exceptions become warnings),
    and it is restored by the last detach. Setting ``mujoco.set_mjcb_sensor`` yourself meanwhile
    replaces raysensor's. ``device``: where the sensors cast (Warp's device name).
    """
    declared = declarations(model)
    if not declared:
        raise ValueError(f"the model declares no raysensor sensors: each needs a <user> sensor and a "
                         f"<custom><text name='{PREFIX}NAME' data='lidar ...'/> (or data='depth ...')")
    handle = AttachedSensors(model, declared, device)
    _HOOK.attach(handle)
    return handle


# ---------------------------------------------------------------- writing declarations into an MjSpec


def _format(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, Mapping):
        return ",".join(f"{k}:{_format(v)}" for k, v in value.items())
    if isinstance(value, (str, int, np.integer)):
        return str(value)
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return ",".join(_format(v) for v in value)


def _effect_words(effects: Sequence) -> list[str]:
    """The text items of effect objects: each parameter that differs from the text's default."""
    words = []
    for e in effects:
        if isinstance(e, fx.MotionDistortion) or not isinstance(e, fx.EFFECT_TYPES):
            raise TypeError(f"effects: each must be one of {', '.join(EFFECTS)} (as raysensor.effects objects), "
                            f"got {e!r}")
        name = _snake(type(e).__name__)
        changed = []
        for p, (_, default) in effect_params(type(e)).items():
            value = getattr(e, p)
            same = dict(value) == dict(default) if p == "reflectivity" else value == default
            if not same:
                changed.append(f"{name}.{p}={_format(dict(value) if p == 'reflectivity' else value)}")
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
    words = [kind] + [f"{k}={_format(v)}" for k, v in keys.items() if v is not None] + _effect_words(effects)
    text = " ".join(words)
    kind, options, parsed, outputs = parse(text, name)
    found = {"site": spec.site, "camera": spec.camera, "body": spec.body}[where](objname)
    if found is None:
        raise ValueError(f"raysensor sensor {name!r}: the spec has no {where} {objname!r}")
    if spec.sensor(name) is not None or spec.text(PREFIX + name) is not None:
        raise ValueError(f"raysensor sensor {name!r}: the spec has a sensor or text of that name already")
    with _naming(name):
        nray, returns = _rays(kind, options, parsed, found.resolution if kind == "depth" and where == "camera"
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
