"""Cross-check against MuJoCo's ``mj_ray``, with the tolerance model that says what rounding allows.

The model (unit-length distances; u = unit roundoff of the kernel's precision, S = size of the
coordinates involved):

* sphere:  |dt| <= 4 u S (1 + 1 / max(cos, sqrt(2 u S / r))), cos = sqrt(r^2 - h^2) / r,
  h = distance from the centre to the ray line;
* plane:   |dt| <= 4 u ((S + t) / |n . d| + t);
* hit/miss may differ only inside the bands |h - r| <= 4 u S (sphere silhouette),
  ||o - c| - r| <= 4 u S (origin on a sphere: then either root may be returned),
  |n . (o - p)| <= 4 u S (origin on a plane),
  |n . d| <= 8 u (ray parallel to a plane) and within the distance bound of a finite plane's edge;
* two different geoms may be reported where their distances agree within the bound (near ties).

mj_ray's own float64 rounding is added to each bound (its textbook quadratic loses ~|f|^2 / r).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .scene import GEOM_PLANE, GEOM_SPHERE, RayHits, _check_bodyexclude, _check_directions, _check_geomgroup

U32 = 2.0**-24
U64 = 2.0**-53
UNIT_ROUNDOFF = {"float32": U32, "float64": U64}

AGREE, IN_BAND, WRONG_GEOM, WRONG_DIST = 0, 1, 2, 3


def spheres_and_planes_only(model: mujoco.MjModel) -> int:
    """Make every geom type raysensor does not cast against invisible to mj_ray (alpha 0, no
    material), in place, so that mj_ray answers the same question; returns how many."""
    other = ~np.isin(model.geom_type, [GEOM_SPHERE, GEOM_PLANE])
    model.geom_rgba[other, 3] = 0
    model.geom_matid[other] = -1
    return int(other.sum())


def mj_ray_reference(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, geomgroup=None, flg_static: bool = True,
                     bodyexclude: int = -1) -> RayHits:
    """``mj_ray`` once per ray, in float64 (slow; the reference). Zero or non-finite ``vec`` raise
    ``ValueError`` here instead of reaching mj_ray, which would end the process."""
    vec = np.asarray(vec, dtype=np.float64)
    _check_directions(vec)
    shape = vec.shape[:-1]
    vec = vec.reshape(-1, 3)
    pnt = np.broadcast_to(np.asarray(pnt, dtype=np.float64), (*shape, 3)).reshape(-1, 3)
    group = _check_geomgroup(geomgroup)
    bodyexclude = _check_bodyexclude(model, bodyexclude)
    dist = np.empty(len(vec))
    geomid = np.empty(len(vec), np.int32)
    normal = np.empty((len(vec), 3))
    gid = np.zeros(1, np.int32)
    for i in range(len(vec)):
        dist[i] = mujoco.mj_ray(model, data, pnt[i], vec[i], group, int(flg_static), bodyexclude, gid, normal[i])
        geomid[i] = gid[0]
    return RayHits(dist.reshape(shape), geomid.reshape(shape), normal.reshape(*shape, 3))


def _norm(a: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a, axis=-1)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _rays(pnt, vec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(origins (R, 3), unit directions (R, 3), |vec| (R,)) in float64 for one world."""
    vec = np.asarray(vec, dtype=np.float64).reshape(-1, 3)
    o = np.broadcast_to(np.asarray(pnt, dtype=np.float64), (len(vec), 3)) if np.ndim(pnt) == 1 else \
        np.asarray(pnt, dtype=np.float64).reshape(-1, 3)
    length = _norm(vec)
    return o, vec / length[:, None], length


class _Geometry:
    """Per-ray float64 geometry of one geom per ray, for the bounds."""

    def __init__(self, model, data, o, u, gid):
        g = np.maximum(gid, 0)
        self.valid = gid >= 0
        self.sphere = self.valid & (model.geom_type[g] == GEOM_SPHERE)
        self.plane = self.valid & (model.geom_type[g] == GEOM_PLANE)
        self.c = data.geom_xpos[g]
        self.axes = np.swapaxes(data.geom_xmat[g].reshape(-1, 3, 3), -1, -2)  # rows: local x, y, z
        self.r = model.geom_size[g, 0]
        self.half = model.geom_size[g, :2]
        self.o, self.u = o, u
        f = o - self.c
        self.f = _norm(f)
        self.h = _norm(f - _dot(f, u)[:, None] * u)
        self.S = np.maximum.reduce([_norm(o), _norm(self.c), self.r, self.f])
        self.nu = _dot(self.axes[:, 2], u)
        self.nw = _dot(self.axes[:, 2], o - self.c)

    def bound(self, t: np.ndarray, eps: float, reference: bool = True) -> np.ndarray:
        """Allowed |dt| (unit length) at distance t, for the kernel's eps plus (``reference``) mj_ray's
        own rounding."""
        S = np.maximum(self.S, t)
        r = np.where(self.r > 0, self.r, 1.0)
        cos = np.sqrt(np.maximum(r * r - self.h * self.h, 0.0)) / r
        out = np.zeros_like(t)
        for e in (eps, U64) if reference else (eps,):
            sph = 4 * e * S * (1 + 1 / np.maximum(cos, np.sqrt(2 * e * S / r)))
            pla = 4 * e * ((S + t) / np.maximum(np.abs(self.nu), 1e-300) + t)
            out += np.where(self.sphere, sph, pla)
        if not reference:
            return out
        # mj_ray's b^2 - ac loses about |f|^2 / (r cos) in float64
        ref = 4 * U64 * self.f**2 / np.maximum(r * cos, 2 * np.sqrt(U64) * self.f)
        return out + np.where(self.sphere, ref, 0.0)

    def on_surface(self, eps: float) -> np.ndarray:
        """Rays whose origin is within rounding of this geom's surface: either root may be returned."""
        tol = 4 * (eps + U64) * self.S
        return self.valid & np.where(self.sphere, np.abs(self.f - self.r) <= tol, np.abs(self.nw) <= tol)

    def in_band(self, eps: float) -> np.ndarray:
        """Rays for which hit/miss of this geom is within rounding (see module docstring)."""
        tol = 4 * (eps + U64) * self.S
        r = np.where(self.r > 0, self.r, 1.0)
        sph = np.abs(self.h - self.r) <= tol + 2 * U64 * self.f**2 / r
        pla = np.abs(self.nu) <= 8 * (eps + U64)
        # near a finite plane's edge: where the ray meets the plane, within the distance bound
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(self.nu < 0, -self.nw / self.nu, 0.0)
        t = np.where(np.isfinite(t) & (t >= 0), t, 0.0)
        hit = self.o + t[:, None] * self.u - self.c
        slack = self.bound(t, eps) + tol
        for k in range(2):
            local = np.abs(_dot(self.axes[:, k], hit))
            pla |= (self.half[:, k] > 0) & (np.abs(local - self.half[:, k]) <= slack)
        return self.on_surface(eps) | (self.valid & np.where(self.sphere, sph, pla))


@dataclass
class Comparison:
    """Per-ray verdicts of a cast against mj_ray. ``status``: AGREE, IN_BAND (a hit/miss or
    geom difference that rounding allows), WRONG_GEOM or WRONG_DIST (failures)."""

    status: np.ndarray
    error: np.ndarray  # |dt| in unit-length distance where both hit the same geom, else 0
    bound: np.ndarray  # the allowed |dt| for those rays
    scale: np.ndarray  # S, the size of the coordinates involved (error / scale is a relative error)

    @property
    def nray(self) -> int:
        return self.status.size

    @property
    def failures(self) -> np.ndarray:
        return np.flatnonzero(self.status >= WRONG_GEOM)

    @property
    def ok(self) -> bool:
        return self.failures.size == 0

    def summary(self) -> str:
        counts = np.bincount(self.status.ravel(), minlength=4)
        agree = self.status == AGREE
        err = self.error[agree]
        ratio = np.max(err / np.maximum(self.bound[agree], 1e-300), initial=0.0)
        return (f"{self.nray} rays: {counts[AGREE]} agree, {counts[IN_BAND]} differ within rounding bands, "
                f"{counts[WRONG_GEOM]} wrong geom, {counts[WRONG_DIST]} beyond the distance bound; "
                f"where they agree max |dt| {np.max(err, initial=0.0):.3g} (worst error/bound {ratio:.3g})")


def compare(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, hits: RayHits, reference: RayHits,
            precision: str = "float32") -> Comparison:
    """Judge ``hits`` (from raysensor) against ``reference`` (from :func:`mj_ray_reference`) for one world."""
    eps = UNIT_ROUNDOFF[precision]
    o, u, length = _rays(pnt, vec)
    g_ours = np.asarray(hits.geomid).reshape(-1)
    g_ref = np.asarray(reference.geomid).reshape(-1)
    t_ours = np.asarray(hits.dist, dtype=np.float64).reshape(-1) * length
    t_ref = np.asarray(reference.dist, dtype=np.float64).reshape(-1) * length
    geo_ours = _Geometry(model, data, o, u, g_ours)
    geo_ref = _Geometry(model, data, o, u, g_ref)

    both = (g_ours >= 0) & (g_ref >= 0)
    dt = np.where(both, np.abs(t_ours - t_ref), 0.0)
    same = g_ours == g_ref
    bound = np.where(same & both, geo_ref.bound(np.maximum(t_ref, 0), eps), 0.0)
    tie_bound = np.maximum(geo_ref.bound(np.maximum(t_ref, 0), eps), geo_ours.bound(np.maximum(t_ours, 0), eps))
    near_tie = both & ~same & (dt <= tie_bound)
    # a nearer answer than the reference is allowed only if our geom is within its band, and a
    # farther one (or a miss) only if the reference's geom is
    ours_nearer = (g_ours >= 0) & ((g_ref < 0) | (t_ours < t_ref))
    flip_ok = np.where(ours_nearer, geo_ours.in_band(eps), geo_ref.in_band(eps))

    status = np.full(len(u), AGREE, np.int8)
    status[same & (dt > bound)] = WRONG_DIST
    status[same & (dt > bound) & geo_ref.on_surface(eps)] = IN_BAND
    differ = ~same
    status[differ] = np.where(near_tie[differ] | flip_ok[differ], IN_BAND, WRONG_GEOM)
    shape = np.shape(hits.geomid)
    scale = np.where(geo_ref.valid, np.maximum(geo_ref.S, t_ref), 0.0)
    return Comparison(status.reshape(shape), np.where(same, dt, 0.0).reshape(shape), bound.reshape(shape),
                      scale.reshape(shape))


def distance_bound(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, hits: RayHits,
                   precision: str = "float32") -> np.ndarray:
    """The most each hit's ``dist`` may differ from the exact distance under the tolerance model, in
    units of |vec| (the kernel's rounding only, not mj_ray's); 0 on a miss."""
    o, u, length = _rays(pnt, vec)
    gid = np.asarray(hits.geomid).reshape(-1)
    t = np.maximum(np.asarray(hits.dist, dtype=np.float64).reshape(-1) * length, 0.0)
    bound = _Geometry(model, data, o, u, gid).bound(t, UNIT_ROUNDOFF[precision], reference=False)
    return np.where(gid >= 0, bound / length, 0.0).reshape(np.shape(hits.geomid))


def surface_residual(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, hits: RayHits,
                     precision: str = "float32") -> tuple[np.ndarray, np.ndarray]:
    """(residual, allowed), in length units: how far each hit point ``pnt + dist * vec`` lies from its
    geom's surface (float64), and the most the tolerance model allows. A point moved by dt along the
    ray from the surface lies within ``2 |dt cos| + dt^2 / r`` of a sphere (cos: the ray's angle to
    the normal) and ``|dt (n . u)|`` of a plane, with |dt| <= :func:`distance_bound`. 0 on a miss."""
    o, u, length = _rays(pnt, vec)
    gid = np.asarray(hits.geomid).reshape(-1)
    geo = _Geometry(model, data, o, u, gid)
    t = np.asarray(hits.dist, dtype=np.float64).reshape(-1) * length
    dt = distance_bound(model, data, pnt, vec, hits, precision).reshape(-1) * length
    rel = o + t[:, None] * u - geo.c
    dist_c = _norm(rel)
    cos = np.abs(_dot(rel, u)) / np.maximum(dist_c, 1e-300)
    r = np.where(geo.r > 0, geo.r, 1.0)
    residual = np.where(geo.sphere, np.abs(dist_c - geo.r), np.abs(_dot(geo.axes[:, 2], rel)))
    allowed = np.where(geo.sphere, 2 * dt * cos + dt**2 / r, dt * np.abs(geo.nu))
    shape = np.shape(hits.geomid)
    return np.where(geo.valid, residual, 0.0).reshape(shape), np.where(geo.valid, allowed, 0.0).reshape(shape)


def check(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, geomgroup=None, flg_static: bool = True,
          bodyexclude: int = -1, *, precision: str = "float32", device: str = "cpu") -> Comparison:
    """Cast with raysensor and with mj_ray, and judge the result with the tolerance model."""
    from .scene import ray

    hits = ray(model, data, pnt, vec, geomgroup, flg_static, bodyexclude, precision=precision, device=device)
    reference = mj_ray_reference(model, data, pnt, vec, geomgroup, flg_static, bodyexclude)
    return compare(model, data, pnt, vec, hits, reference, precision)
