"""The sensors of an attached model (:class:`AttachedSensors`, made by :func:`attach`): what the callback
calls for that model, each stage."""

from __future__ import annotations

import threading
import weakref
from collections.abc import Iterator, Mapping

import mujoco
import numpy as np

from ..sensors.camera import DepthCamera
from ..sensors.lidar import Lidar
from .callback import HOOK, warn
from .declare import Declaration, declarations, values
from .keys import PREFIX


def step_of(model: mujoco.MjModel, data: mujoco.MjData) -> int:
    """The step that keys an attached sensor's random draws (its ``frame``): ``round(data.time /
    timestep)``, so ``mj_forward`` and ``mj_step`` from one state draw alike and a reset replays."""
    dt = float(model.opt.timestep)
    return int(round(data.time / dt)) % 2**31 if dt > 0 else 0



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
        return HOOK.attached.get(self.model._address) is self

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
            warn(f"raysensor sensor {d.name!r} failed at t={data.time:g}: {err}; its sensordata reads NaN")
        self.errors[d.name] = str(err)

    def detach(self) -> None:
        """Stop filling this model's sensors; the last detach restores the callback set before attach."""
        HOOK.detach(self)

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
    HOOK.attach(handle, handle._fill)
    return handle
