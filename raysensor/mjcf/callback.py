"""MuJoCo's sensor callback while sensors are attached (:data:`HOOK`), and its guards.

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
import glob
import os
import threading
import typing
import warnings
from collections.abc import Callable

import mujoco

SENSOR_FN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)  # mjfSensor
_LOOKUP_FN = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p)  # the bindings' raw pointer -> wrapper lookup


def warn(message: str) -> None:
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
        self.attached: dict[int, typing.Any] = {}  # the handles, by the address of their model's mjModel
        self.fills: dict[int, Callable[[mujoco.MjData, int], None]] = {}  # each handle's work, by the same
        self.native = SENSOR_FN(self._native)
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
            fill = self.fills.get(model._address)
            if fill is not None:
                fill(data, stage)
            if self.previous_python is not None:
                try:
                    self.previous_python(model, data, stage)
                except Exception as err:  # noqa: BLE001
                    warn(f"the mjcb_sensor callback set before raysensor.attach raised {type(err).__name__}: {err} "
                         "(while raysensor is attached, it cannot stop mj_step)")
        except KeyboardInterrupt:
            _thread.interrupt_main()  # raised again once mj_step returns
        except BaseException as err:  # noqa: BLE001
            warn(f"raysensor's sensor callback failed: {type(err).__name__}: {err}")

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
        self.previous_native = SENSOR_FN(ctypes.cast(self.previous, ctypes.c_void_p).value) if native else None
        self.previous_python = self.previous if self.previous is not None and not native else None
        mujoco.set_mjcb_sensor(self._python)  # the bindings point mjcb_sensor at their trampoline to _python
        if not self.slot.value or not self.wrapped_model or not self.wrapped_data:
            mujoco.set_mjcb_sensor(self.previous)
            raise RuntimeError(f"raysensor.attach: this mujoco {mujoco.__version__} build does not expose mjcb_sensor "
                               "and its wrapper lookups as raysensor expects")
        self.trampoline = SENSOR_FN(self.slot.value)
        self.slot.value = ctypes.cast(self.native, ctypes.c_void_p).value

    def _uninstall(self) -> None:
        if self.slot.value == ctypes.cast(self.native, ctypes.c_void_p).value:
            mujoco.set_mjcb_sensor(self.previous)
        else:
            warn("mujoco's mjcb_sensor was replaced while raysensor sensors were attached; it is left as it is")
        self.previous = self.previous_native = self.previous_python = None

    def attach(self, handle: typing.Any, fill: Callable[[mujoco.MjData, int], None]) -> None:
        """Have MuJoCo's sensor calls for ``handle.model`` call ``fill(data, stage)``; the first installs
        the hook. Raises ValueError if that model is attached already."""
        with self.lock:
            if handle.model._address in self.attached:
                raise ValueError("this model is attached already: detach its sensors first (or use that handle)")
            if not self.attached:
                self._install()
            self.attached[handle.model._address] = handle
            self.fills[handle.model._address] = fill

    def detach(self, handle: typing.Any) -> bool:
        """Stop the calls for ``handle.model`` if ``handle`` attached it (else False); the last restores the
        callback set before."""
        with self.lock:
            if self.attached.get(handle.model._address) is not handle:
                return False
            del self.attached[handle.model._address]
            del self.fills[handle.model._address]
            if not self.attached:
                self._uninstall()
            return True


HOOK = _Hook()  # the one hook: MuJoCo has one mjcb_sensor
