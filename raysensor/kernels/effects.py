"""The effects' Warp code: the per-ray status, the parameters struct, the one function that applies a
sensor's effects to a ray (the cast kernel compiles it in) and the effects kernel that applies it after
a cast. The effects themselves, their order and their draws: :mod:`raysensor.effects`."""

import functools
from enum import IntEnum

import warp as wp

from .types import EFFECTS_TILE, PRECISIONS


class Status(IntEnum):
    """Per-ray status (``scan.status`` / ``frame.status``, uint8)."""

    HIT = 0
    NO_RETURN = 1  # nothing hit
    BEYOND_MAX = 2  # measured range above max_range
    TOO_NEAR = 3  # measured range below min_range
    DROPPED = 4  # removed by Dropout or IntensityDropout


# one random stream per drawing effect, so turning one effect on does not change another's numbers
STREAM_DROPOUT, STREAM_INTENSITY_DROPOUT, STREAM_NOISE, STREAM_STEREO = 1, 2, 3, 4


@functools.cache
def params_struct(precision: str):
    """The Warp struct of an effects launch's constant scalar arguments (the sensor's), in one precision."""
    scalar = PRECISIONS[precision][0]

    @wp.struct
    class Params:
        seed: int
        mask: int  # which compiled-in effects apply (bit k: effects_func's flag k); 0: none, the bare cast
        attenuation: scalar
        s0: scalar
        s1: scalar
        s2: scalar
        bias: scalar
        resolution: scalar
        p_drop: scalar
        p_zero_intensity: scalar
        intensity_limit: scalar
        min_range: scalar
        max_range: scalar
        fill_no_return: scalar
        fill_beyond: scalar
        fill_near: scalar
        fill_dropped: scalar
        stereo_k: scalar  # StereoDepth: subpixel / (fx baseline), 1/m
        min_depth: scalar
        max_depth: scalar
        cam_width: int  # the camera's pixel rays, for each ray's cosine to the optical axis
        cam_cx: scalar
        cam_cy: scalar
        cam_inv_fx: scalar
        cam_inv_fy: scalar

    return Params


@functools.cache
def effects_func(precision: str, limits: bool, noise: bool, quantize: bool, dropout: bool, intensity_dropout: bool,
                 intensity: bool, falloff: bool, stereo: bool = False, masked: bool = False):
    """One ray's effects, for one combination (the code of every effect that is off is not compiled
    in; with ``masked``, ``p.mask`` says which of those apply, so that one kernel serves sensors with
    different effects): ``f(p, d, geom, normal, u, key, ray, refl, refl_first) -> (range, status, intensity)`` for the cast's
    distance ``d`` along the unit ray (-1 on a miss), its geom id and normal, the world-frame
    direction ``u`` (read by Intensity only), the world's key (:func:`draw_key` of the seed, the key's
    world index and frame counter: the same for all of a world's rays), the ray's index, and each
    geom's reflectivity at ``refl[refl_first + geom]``. StereoDepth reads a camera's ray index as its
    pixel, row-major, for the pixel ray's cosine to the optical axis.
    The one place of the effects' numerics: the effects kernel and the cast kernel both call it."""
    scalar = PRECISIONS[precision][0]
    vec3 = wp.types.vector(3, scalar)
    Params = params_struct(precision)
    zero, one = scalar(0.0), scalar(1.0)
    hit, no_return, beyond, near, dropped = (wp.uint8(int(s)) for s in Status)
    random = noise or dropout or intensity_dropout or stereo
    half = scalar(0.5)

    @wp.func
    def on(p: Params, bit: int) -> bool:
        """Does the effect of flag ``bit`` apply (always, unless ``masked``)?"""
        if wp.static(masked):
            return (p.mask & (1 << bit)) != 0
        return True

    @wp.func
    def apply_one(p: Params, dist: scalar, geom: int, normal: vec3, u: vec3, world_key: int, ray: int,
                  refl: wp.array(dtype=scalar), refl_first: int):
        d = dist
        s = hit
        if geom < 0:
            s = no_return
        key = wp.uint32(0)
        if wp.static(random):
            key = wp.rand_init(world_key, ray)
        value = zero
        if wp.static(intensity):
            if s == hit and on(p, 5):
                value = refl[refl_first + geom] * wp.abs(wp.dot(normal, u)) * wp.exp(-p.attenuation * d)
                if wp.static(falloff):
                    if on(p, 6):
                        value = value / (d * d)
        if wp.static(dropout):
            if s == hit and on(p, 3):
                state = wp.rand_init(wp.int32(key), wp.static(STREAM_DROPOUT))
                if wp.randf(state) < p.p_drop:
                    s = dropped
        if wp.static(intensity_dropout):
            if s == hit and on(p, 4):
                state = wp.rand_init(wp.int32(key), wp.static(STREAM_INTENSITY_DROPOUT))
                if wp.randf(state) < p.p_zero_intensity * wp.max(zero, one - value / p.intensity_limit):
                    s = dropped
        if wp.static(noise):
            if s == hit and on(p, 1):
                state = wp.rand_init(wp.int32(key), wp.static(STREAM_NOISE))
                d = d + p.bias + (p.s0 + (p.s1 + p.s2 * d) * d) * scalar(wp.randn(state))
        cosine = one  # of the pixel's ray to the optical axis: depth = d * cosine
        if wp.static(stereo):
            if s == hit and on(p, 7):
                row = ray // p.cam_width
                x = (scalar(ray - row * p.cam_width) + half - p.cam_cx) * p.cam_inv_fx
                y = (scalar(row) + half - p.cam_cy) * p.cam_inv_fy
                cosine = one / wp.sqrt(one + x * x + y * y)
                z = d * cosine
                state = wp.rand_init(wp.int32(key), wp.static(STREAM_STEREO))
                d = (z + p.stereo_k * z * z * scalar(wp.randn(state))) / cosine
        if wp.static(quantize):
            if on(p, 2):
                d = p.resolution * wp.round(d / p.resolution)
        if wp.static(limits):
            if s == hit and on(p, 0):
                if d > p.max_range:
                    s = beyond
                elif d < p.min_range:
                    s = near
        if wp.static(stereo):
            if s == hit and on(p, 7):
                if d * cosine > p.max_depth:
                    s = beyond
                elif d * cosine < p.min_depth:
                    s = near
        r = d
        if s == no_return:
            r = p.fill_no_return
        elif s == beyond:
            r = p.fill_beyond
        elif s == near:
            r = p.fill_near
        elif s == dropped:
            r = p.fill_dropped
        if s != hit:
            value = zero
        return r, s, value

    return apply_one


@wp.func
def draw_key(seed: int, world: int, frame: int) -> int:
    """The random draws' key of a world's rays in one frame (each ray's draws then hash in its index)."""
    return wp.int32(wp.rand_init(wp.int32(wp.rand_init(seed, world)), frame))


@functools.cache
def effects_kernel(precision: str, *flags: bool) -> wp.Kernel:
    """The post-processing kernel for one combination of effects (``flags`` as :func:`effects_func`'s;
    a tile of ``EFFECTS_TILE`` rays per thread), for casts whose effects are not applied in the cast kernel."""
    scalar = PRECISIONS[precision][0]
    vec3 = wp.types.vector(3, scalar)
    mat33 = wp.types.matrix((3, 3), scalar)
    Params = params_struct(precision)
    apply_one = effects_func(precision, *flags)
    intensity = flags[5]
    hit = wp.uint8(int(Status.HIT))

    @wp.kernel(module="unique", enable_backward=False, module_options={"fuse_fp": False})  # as the cast: no FMA
    def apply(
        p: Params,
        dist: wp.array(dtype=scalar),  # the cast's distance along the unit ray, -1 on a miss
        vec: wp.array(dtype=vec3),  # unit ray directions, rotated by rot into the world frame
        rot: wp.array(dtype=mat33),
        world: wp.array(dtype=wp.int32),  # the key's world index of each world of the batch
        refl: wp.array(dtype=scalar),  # per geom
        total: int,  # rays in the launch (worlds x nray)
        nray: int,
        vec_wstride: int,
        rot_wstride: int,
        frame: int,
        ray_offset: int,  # the key's ray index is ray_offset + ray
        geomid: wp.array(dtype=wp.int32),  # read, and set to -1 where the status is not HIT
        normal: wp.array(dtype=vec3),  # read, and zeroed where the status is not HIT
        out_range: wp.array(dtype=scalar),
        status: wp.array(dtype=wp.uint8),
        out_intensity: wp.array(dtype=scalar),
        start: int,  # this launch's first tile (see launch.launch_sliced)
    ):
        k0 = (wp.tid() + start) * wp.static(EFFECTS_TILE)
        for l in range(wp.static(EFFECTS_TILE)):
            k = k0 + l
            if k < total:
                w = k // nray
                i = k - w * nray
                u = vec3()
                if wp.static(intensity):
                    u = rot[w * rot_wstride] * vec[w * vec_wstride + i]
                r, s, value = apply_one(p, dist[k], geomid[k], normal[k], u, draw_key(p.seed, world[w], frame),
                                        ray_offset + i, refl, 0)
                out_range[k] = r
                status[k] = s
                if s != hit:
                    geomid[k] = -1
                    normal[k] = vec3()
                if wp.static(intensity):
                    out_intensity[k] = value

    return apply
