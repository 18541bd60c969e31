"""The text of a declared sensor: its keys (:data:`KEYS`), its effects (:data:`EFFECTS`) and how each
value reads and is written."""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from .. import effects as fx
from ..sensors import patterns

PREFIX = "raysensor:"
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


def snake_case(name: str) -> str:
    """A class name in snake_case: ``RangeNoise`` -> ``range_noise`` (an effect's name in the text)."""
    return "".join("_" + c.lower() if c.isupper() and i else c.lower() for i, c in enumerate(name))


# the effects by the snake_case name of their class (MotionDistortion needs two states: not declarable)
EFFECTS: dict[str, type] = {snake_case(t.__name__): t for t in fx.EFFECT_TYPES}
FILLS = ("no_return", "beyond_max", "too_near", "dropped")  # RangeLimits' fills: -1 in the text by default


def effect_params(effect: type) -> dict[str, tuple[Parser, object]]:
    """An effect class's parameters in order: name -> (parser, the text's default or dataclasses.MISSING)."""
    params = {}
    for f in dataclasses.fields(effect):
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        if effect is fx.RangeLimits and f.name in FILLS:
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
        params = ", ".join(p if d is dataclasses.MISSING else f"{p} ({format_value(d) if d != {} else '{}'})"
                           for p, (_, d) in effect_params(cls).items())
        rows.append(f"| `{name}` | `{cls.__name__}` | {params} |")
    return "\n".join(rows)


def format_value(value: object) -> str:
    """A Python value as the text writes it: true/false, numbers, words, comma-separated sequences and
    key:value pairs."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, Mapping):
        return ",".join(f"{k}:{format_value(v)}" for k, v in value.items())
    if isinstance(value, (str, int, np.integer)):
        return str(value)
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return ",".join(format_value(v) for v in value)
