"""Launching: :func:`launch_sliced`, which replays recorded launches and splits a CPU launch into
chunks run by a thread pool (one Warp CPU launch runs on one core), and the pool's fork hook. The
cast and the effects launch through it (the culling tree's refit replays a launch of its own:
:func:`.bvh.refit_tree`)."""

import functools
import itertools
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

MIN_TILES_PER_THREAD = 256  # below this many tiles per thread a split launch gains nothing (docs/benchmarks.md)
MIN_RAYS_PER_THREAD = 8192  # the cast's threshold in rays (256 of the tiles of 32 it was measured with)
CHUNKS_PER_THREAD = 16  # a split launch's runs of consecutive tiles, taken by whichever thread is free
MIN_CHUNK_TILES = 64  # ... of at least this many tiles (each launch costs a few µs)
CPU_COUNT = os.cpu_count() or 1  # threads=None: one per core


@functools.cache
def _pool(nthreads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=nthreads, thread_name_prefix="raysensor")


# A fork()ed child inherits the cached thread pool without its worker threads: a split cast would wait
# for ever. Forget the pool in the child; the first split cast there builds a new one.
os.register_at_fork(after_in_child=_pool.cache_clear)

# Recorded launches are kept per thread (a Launch holds its packed arguments, and its staging buffers
# are written before each replay, so threads must not share one).
_recorded = threading.local()
RECORDED_MAX = 32  # launch shapes kept per thread; the oldest is dropped
# A numpy argument up to this size is copied into a buffer that its recorded launch holds (about 1 us,
# against about 6 to wrap an array and pack it again); a larger one is passed by its own memory.
STAGE_BYTES = 1 << 16


def _numpy_dtype(arg_type):
    """The numpy scalar type of an array argument's elements; None for other arguments and arrays of structs."""
    if not wp.types.is_array(arg_type):
        return None
    try:
        return wp.dtype_to_numpy(getattr(arg_type.dtype, "_wp_scalar_type_", arg_type.dtype))
    except TypeError:  # a struct
        return None


class _Slot:
    """What one kernel argument, or one field of a struct argument, of a recorded launch holds: a
    wp.array, a number, a struct or the staging buffer of a numpy array; ``assign`` passes a new one."""

    def __init__(self, wp_type, assign, device: wp.Device) -> None:
        self.type, self.dtype, self.assign, self.device = wp_type, _numpy_dtype(wp_type), assign, device
        self.held = self._alive = self._source = None

    def bind(self, value) -> np.ndarray | None:
        """Pass ``value``; for a numpy array, the host array the kernel reads or writes (its staging
        buffer, or its own memory). A read-only array that owns its memory, passed again, is taken as
        unchanged (a state's arrays: they are never edited)."""
        if value is self.held:
            return None
        if type(value) is np.ndarray:
            held = self.held
            if isinstance(held, np.ndarray) and held.shape == value.shape:
                if value is not self._source or value.flags.writeable or value.base is not None:
                    held[...] = value  # (a third of np.copyto's time; both cast as needed)
                    self._source = value
                return held
            staged = value.size * np.dtype(self.dtype).itemsize <= STAGE_BYTES and self.device.is_cpu
            host = np.empty(value.shape, self.dtype) if staged else np.ascontiguousarray(value, self.dtype)
            if staged:
                host[...] = value
                self._source = value
            arr = wp.array(host, dtype=self.type.dtype, device=self.device, copy=not self.device.is_cpu)
            self.assign(arr)
            self.held = host if staged else None
            self._alive = arr  # (with its memory) until the next run
            return host
        if not (isinstance(value, (int, float)) and type(value) is type(self.held) and value == self.held):
            self.held = value
            self.assign(value)
        return None


class _Recorded:
    """The recorded launches of one kernel over ``total`` tiles on ``workers`` threads (cut into
    chunks where more than one: see launch_sliced), with what their arguments hold. A struct
    argument given as a dict of its fields is one struct instance per recording, whose fields bind as
    arguments do (the launches read the instance when they run)."""

    def __init__(self, kernel: wp.Kernel, total: int, workers: int, values: list, device: wp.Device) -> None:
        types = [a.type for a in kernel.adj.args]
        first = []  # numpy arguments get placeholders, dict ones their struct instance; run() binds them
        for v, t in zip(values, types):
            first.append(t() if isinstance(v, dict) else
                         wp.empty((0,) * t.ndim, t.dtype, device=device) if isinstance(v, np.ndarray) else v)
        size = max(-(-total // (workers * CHUNKS_PER_THREAD)), MIN_CHUNK_TILES) if workers > 1 else total
        self.chunks = [wp.launch(kernel, dim=min(size, total - start), inputs=[*first, start], device=device,
                                 record_cmd=True) for start in range(0, total, size)]
        self.workers = workers
        self.slots: list = []
        for i, (v, t) in enumerate(zip(values, types)):
            if isinstance(v, dict):
                inst = first[i]
                self.slots.append({name: _Slot(var.type, functools.partial(setattr, inst, name), device)
                                   for name, var in t.vars.items()})
            else:
                self.slots.append(_Slot(t, functools.partial(self._set, i), device))
        self.device = device

    def _set(self, i: int, value) -> None:
        for cmd in self.chunks:
            cmd.set_param_at_index(i, value)

    def run(self, inputs: list, outputs: list, nthreads: int) -> None:
        staged_out = []
        gpu, nin = not self.device.is_cpu, len(inputs)
        for i, v in enumerate((*inputs, *outputs)):
            slot = self.slots[i]
            pairs = ((slot[name], field) for name, field in v.items()) if type(v) is dict else ((slot, v),)
            if i < nin:
                for s, value in pairs:
                    s.bind(value)
                continue
            for s, value in pairs:
                if gpu and type(value) is np.ndarray:
                    raise TypeError("launch_sliced: a GPU launch's outputs must be wp.arrays (copy them back yourself)")
                host = s.bind(value)
                if host is not None and host is not value:
                    staged_out.append((value, host))
        if self.workers == 1:
            self.chunks[0].launch()
        else:
            taken = itertools.count()  # (its next() is atomic)
            pending = [_pool(nthreads).submit(self._take, taken) for _ in range(self.workers - 1)]
            self._take(taken)  # the calling thread takes chunks too
            for job in pending:
                job.result()
        for out, host in staged_out:
            out[...] = host

    def _take(self, taken: itertools.count) -> None:
        """Launch the next chunk not yet taken until none is left."""
        for k in taken:
            if k >= len(self.chunks):
                return
            self.chunks[k].launch()


def launch_sliced(kernel: wp.Kernel, total: int, inputs: list, outputs: list, device: wp.Device,
                  threads: int | None = None, owner: object = None, min_tiles: int = MIN_TILES_PER_THREAD) -> None:
    """Launch ``kernel`` over ``total`` tiles with ``inputs`` and then ``outputs`` for all its
    arguments but the last; on the CPU, split over a thread pool.

    The kernel's last argument is ``start``: its thread i takes tile ``i + start``. A split launch
    is cut into CHUNKS_PER_THREAD runs of consecutive tiles per thread (of MIN_CHUNK_TILES or
    more), which the threads take in turn as each finishes one, so that a core slowed by other work
    takes fewer (and the dear parts of an image, the robot amid the sky, are shared out); chunks
    write disjoint outputs. One Warp CPU launch runs on one core, and a launch releases the GIL, so
    chunks run in parallel.

    Arguments may be wp.arrays, numbers, structs, on the CPU numpy arrays (the kernel reads them, or
    writes them where they are outputs), and for a struct argument a dict of its fields, each one of
    these (a field left out keeps what it held: give every field the kernel reads). Launches are
    recorded once per shape and thread and replayed: only arguments that changed are packed again (a
    wp.array or struct that is another object — so a struct must not be edited after it is first
    passed — a number of another value); small numpy arrays go through staging buffers bound once
    (see STAGE_BYTES). ``owner`` (a Scene,
    a sensor's effects) keeps launches of its own, so that callers taking turns do not repack each
    other's arguments. ``min_tiles``: the fewest tiles a thread takes (fewer are not worth one).
    """
    if total == 0:
        return
    nthreads = threads or CPU_COUNT
    workers = 1 if not device.is_cpu else max(1, min(nthreads, total // min_tiles))
    cache = getattr(_recorded, "launches", None)
    if cache is None:
        cache = _recorded.launches = {}
    key = (kernel, device.alias, total, workers, id(owner))
    recorded = cache.pop(key, None)
    if recorded is None:
        recorded = _Recorded(kernel, total, workers, [*inputs, *outputs], device)
        if len(cache) >= RECORDED_MAX:
            cache.pop(next(iter(cache)))
    cache[key] = recorded  # most recent last
    recorded.run(inputs, outputs, nthreads)
