"""Cross-check against MuJoCo's ``mj_ray``, with the tolerance model that says what rounding allows.

The model (unit-length distances; u = unit roundoff of the kernel's precision; S = size of the
coordinates involved, measured from the cast's reference point, the first ray's origin, about which
raysensor recentres; n = mj_ray's normal at the hit, cos = |n . d|):

* sphere:  |dt| <= 4 u S (1 + 1 / max(cos, sqrt(2 u S / r))), cos = sqrt(r^2 - h^2) / r,
  h = distance from the centre to the ray line;
* plane:   |dt| <= 4 u ((S + t) / |n . d| + t);
* the other types, by the shape of the surface hit (:data:`CURVATURE`): flat faces (box faces,
  cylinder caps, mesh and height-field triangles, a height field's sides and base) as the plane;
  curved ones (capsule, cylinder side, ellipsoid) as a sphere of the surface's smallest radius of
  curvature rho: |dt| <= 8 u (S + t) / max(cos, sqrt(2 u S / rho));
* hit/miss may differ only inside the bands |h - r| <= 4 u S (sphere silhouette),
  ||o - c| - r| <= 4 u S (origin on a sphere: then either root may be returned),
  |n . (o - p)| <= 4 u S (origin on a plane),
  |n . d| <= 8 u (ray parallel to a plane) and within the distance bound of a finite plane's edge;
  for the other types, where mj_ray's own answer for that geom changes when the ray is moved by
  the band's width (4 u S plus the distance bound, plus mj_ray's 4 u |f|^2 / r on curved surfaces;
  mj_ray's rounding counted 16 times for meshes and height fields, whose triangle test is not
  watertight) across or along itself: edges, corners,
  rims, silhouettes and origins on the surface, found by probing mj_ray rather than by formula; and
  where our hit on a mesh lies within that width of one of its edges or vertices and mj_ray misses;
* two different geoms may be reported where their distances agree within the bound (near ties).

mj_ray's own float64 rounding is added to each bound (its textbook quadratic loses ~|f|^2 / r).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from .kernels.types import (GEOM_BOX, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_ELLIPSOID, GEOM_HFIELD, GEOM_MESH, GEOM_PLANE,
                        GEOM_SPHERE, GEOM_TYPES)
from .checks import check_bodyexclude, check_directions, check_geomgroup
from .scene import RayHits

U32 = 2.0**-24
U64 = 2.0**-53
UNIT_ROUNDOFF = {"float32": U32, "float64": U64}

AGREE, IN_BAND, WRONG_GEOM, WRONG_DIST = 0, 1, 2, 3

# Per geom type, the smallest radius of curvature of its surface from geom_size (n, 3) (inf: flat
# faces only), for the distance bound of the types without a formula of their own. The sphere and
# the plane have theirs (module docstring).
CURVATURE = {
    GEOM_CAPSULE: lambda s: s[:, 0],
    GEOM_CYLINDER: lambda s: s[:, 0],
    GEOM_ELLIPSOID: lambda s: s.min(axis=1) ** 2 / s.max(axis=1),
    GEOM_BOX: lambda s: np.full(len(s), np.inf),
    GEOM_MESH: lambda s: np.full(len(s), np.inf),
    GEOM_HFIELD: lambda s: np.full(len(s), np.inf),
}
assert set(CURVATURE) | {GEOM_SPHERE, GEOM_PLANE} == set(GEOM_TYPES)


def mj_ray_geom(model: mujoco.MjModel, data: mujoco.MjData, geom: int, pnt, vec) -> float:
    """mj_ray's answer for one geom alone (no filters, but its geom_rbound test), in units of |vec|;
    -1 on a miss."""
    pnt, vec = np.asarray(pnt, np.float64), np.asarray(vec, np.float64)
    rbound = model.geom_rbound[geom]
    if rbound > 0:  # mj_ray's bounding-sphere test (raysensor.kernels.primitives.within_rbound)
        f = data.geom_xpos[geom] - pnt
        along = f @ vec / np.linalg.norm(vec)
        if f @ f - along * along > rbound * rbound or along < -rbound:
            return -1.0
    t = int(model.geom_type[geom])
    if t == GEOM_MESH:
        return mujoco.mj_rayMesh(model, data, geom, pnt, vec, None)
    if t == GEOM_HFIELD:
        return mujoco.mj_rayHfield(model, data, geom, pnt, vec, None)
    return mujoco.mju_rayGeom(data.geom_xpos[geom], data.geom_xmat[geom], model.geom_size[geom], pnt, vec, t, None)


def without_geoms(model: mujoco.MjModel, geoms) -> mujoco.MjModel:
    """A copy of ``model`` in which mj_ray (and mj_multiRay) skip the geoms ``geoms`` (ids): they are
    made invisible (no material, rgba alpha 0). The model itself when ``geoms`` is empty."""
    geoms = np.asarray(geoms, dtype=np.int64).reshape(-1)
    if not len(geoms):
        return model
    hidden = copy.copy(model)
    hidden.geom_matid[geoms] = -1
    hidden.geom_rgba[geoms, 3] = 0
    return hidden


def mj_ray_reference(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, geomgroup=None, flg_static: bool = True,
                     bodyexclude: int = -1, geomexclude=()) -> RayHits:
    """``mj_ray`` once per ray, in float64 (slow; the reference). Zero or non-finite ``vec`` raise
    ``ValueError`` here instead of reaching mj_ray, which would end the process. ``geomexclude``:
    geom ids skipped as well (a sensor's :meth:`excluded_geoms`; see :func:`without_geoms`)."""
    vec = np.asarray(vec, dtype=np.float64)
    check_directions(vec)
    shape = vec.shape[:-1]
    vec = vec.reshape(-1, 3)
    pnt = np.broadcast_to(np.asarray(pnt, dtype=np.float64), (*shape, 3)).reshape(-1, 3)
    group = check_geomgroup(geomgroup)
    bodyexclude = check_bodyexclude(model, bodyexclude)
    model = without_geoms(model, geomexclude)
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
    """Per-ray float64 geometry of one geom per ray (with its normal there, zeros on a miss), for the
    bounds."""

    def __init__(self, model, data, o, u, gid, normal, length=None, vec=None):
        g = np.maximum(gid, 0)
        self.length = np.ones(len(u)) if length is None else length
        self.vec = u * self.length[:, None] if vec is None else vec  # as given: mj_ray's edges depend on its bits
        self.model, self.data, self.gid = model, data, gid
        self.valid = gid >= 0
        gtype = model.geom_type[g]
        self.sphere = self.valid & (gtype == GEOM_SPHERE)
        self.plane = self.valid & (gtype == GEOM_PLANE)
        self.other = self.valid & ~self.sphere & ~self.plane
        self.c = data.geom_xpos[g]
        self.axes = np.swapaxes(data.geom_xmat[g].reshape(-1, 3, 3), -1, -2)  # rows: local x, y, z
        size = model.geom_size[g]
        self.r = size[:, 0]
        self.half = size[:, :2]
        self.o, self.u = o, u
        f = o - self.c
        self.f = _norm(f)
        self.h = _norm(f - _dot(f, u)[:, None] * u)
        ref = o[:1] if len(o) else np.zeros((1, 3))  # raysensor recentres on the first ray's origin
        self.S = np.maximum.reduce([_norm(o - ref), _norm(self.c - ref), model.geom_rbound[g], self.f])
        self.S_world = np.maximum.reduce([_norm(o), _norm(self.c), model.geom_rbound[g], self.f])
        self.nu = _dot(self.axes[:, 2], u)
        self.nw = _dot(self.axes[:, 2], o - self.c)
        # the other types: the surface's curvature where it was hit (inf on flat faces: a cylinder's caps)
        self.cos = np.abs(_dot(np.asarray(normal, np.float64).reshape(-1, 3), u))
        rho = np.full(len(g), np.inf)
        for t, curvature in CURVATURE.items():
            of = self.other & (gtype == t)
            rho[of] = curvature(size[of])
        axial = (gtype == GEOM_CYLINDER) & (np.abs(_dot(normal.reshape(-1, 3), self.axes[:, 2])) > 0.5)
        self.rho = np.where(axial, np.inf, rho)

    def bound(self, t: np.ndarray, eps: float, reference: bool = True) -> np.ndarray:
        """Allowed |dt| (unit length) at distance t, for the kernel's eps plus (``reference``) mj_ray's
        own rounding."""
        r = np.where(self.r > 0, self.r, 1.0)
        cos = np.sqrt(np.maximum(r * r - self.h * self.h, 0.0)) / r
        out = np.zeros_like(t)
        for e, S0 in ((eps, self.S), (U64, self.S_world)) if reference else ((eps, self.S),):
            S = np.maximum(S0, t)
            sph = 4 * e * S * (1 + 1 / np.maximum(cos, np.sqrt(2 * e * S / r)))
            pla = 4 * e * ((S + t) / np.maximum(np.abs(self.nu), 1e-300) + t)
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                floor = np.where(np.isfinite(self.rho), np.sqrt(2 * e * S / self.rho), 0.0)
                oth = 8 * e * ((S + t) / np.maximum(np.maximum(self.cos, floor), 1e-300) + t)
            out += np.where(self.sphere, sph, np.where(self.plane, pla, oth))
        if not reference:
            return out
        # mj_ray's b^2 - ac loses about |f|^2 / (r cos) in float64 (also in its other quadrics)
        ref = 4 * U64 * self.f**2 / np.maximum(r * cos, 2 * np.sqrt(U64) * self.f)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # rho is inf on flat faces
            ref_other = np.where(np.isfinite(self.rho), 4 * U64 * self.f**2 / np.maximum(
                self.rho * self.cos, 2 * np.sqrt(U64) * self.f), 0.0)
        return out + np.where(self.sphere, ref, np.where(self.other, ref_other, 0.0))

    def on_surface(self, eps: float) -> np.ndarray:
        """Rays whose origin is within rounding of this sphere's or plane's surface: either root may be
        returned (the other types: see :meth:`probe`)."""
        tol = 4 * (eps + U64) * self.S
        return (self.sphere & (np.abs(self.f - self.r) <= tol)) | (self.plane & (np.abs(self.nw) <= tol))

    def probe(self, rays: np.ndarray, eps: float, t: np.ndarray, target: np.ndarray) -> np.ndarray:
        """For the other types, at the given ray indices: is the other answer (distance ``target``,
        < 0 for a miss) one that mj_ray gives this geom for a ray within the band's width of this one?
        True if the origin lies on the surface (either root, or none, may be found), if a ray moved
        across itself (8 directions, 3 distances) or along itself hits where this one misses or the other way
        round, if a moved ray lands nearer to ``target`` than this one does (a jump in the surface: a
        seam that mj_ray's own rounding opens, a non-convex mesh's silhouette), or if ``target`` lies
        within the range of the moved rays' distances (an edge between two faces). Where this ray
        misses and the other cast hits, rays aimed at points near that hit are tried too."""
        out = np.zeros(len(rays), bool)
        if not len(rays):
            return out
        bound = self.bound(t, eps)
        for k, i in enumerate(rays):
            g = int(self.gid[i])
            o, u = self.o[i], self.u[i]
            # the band's width across the ray: the rounding of the coordinates, and the distance bound
            # as it moves the hit point across the ray (times cos: a grazing ray's long distance error
            # is mostly along the surface); times sqrt(2), so that a sideways move crosses any edge
            # within it. mj_ray's triangle test is not watertight (it solves for barycentric coordinates
            # about the ray's origin): at an edge or vertex its cracks open by several units of its
            # rounding, so triangle sets are probed at 16 of them.
            ref = 16 * U64 if self.model.geom_type[g] in (GEOM_MESH, GEOM_HFIELD) else U64
            across_bound = bound[i] * self.cos[i] if np.isfinite(bound[i]) else 0.0
            # mj_ray's quadrics (b^2 - ac) place a curved surface only to about |f|^2 u / r, and the
            # seams between its parts (a capsule's caps and side) open by as much
            quadric = 4 * U64 * self.f[i] ** 2 / self.rho[i] if np.isfinite(self.rho[i]) else 0.0
            width = np.sqrt(2) * (4 * (eps + ref) * max(self.S[i], t[i]) + min(across_bound, bound[i]) + quadric)
            e1 = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(u, e1)
            # the diagonals too: an axis-aligned edge can lie along e1 or e2
            across = (e1, e2, (e1 + e2) / np.sqrt(2), (e1 - e2) / np.sqrt(2))
            vec = self.vec[i]
            base = mj_ray_geom(self.model, self.data, g, o, vec) * self.length[i]
            if 0 <= base <= width:
                out[k] = True
                continue
            # at a few distances up to the width: a sliver (a mesh's open edge) can lie within it
            moved = [mj_ray_geom(self.model, self.data, g, o + width * step * e, vec) * self.length[i]
                     for e in (*across, u) for step in (-1.0, -0.25, -1 / 16, 1 / 16, 0.25, 1.0)]
            if target[i] >= 0 and base < 0 and self.model.geom_type[g] == GEOM_MESH and _near_mesh_edge(
                    self.model, self.data, g, o + target[i] * u, width):
                out[k] = True  # our hit touches an edge or vertex: a miss there is as right
                continue
            if target[i] >= 0 and base < 0:
                # our hit has no counterpart here: aim rays at points within the width of our hit
                # point (a corner or vertex can be too small for the moves above to meet it)
                aim = o + target[i] * u + width * np.random.default_rng(i).uniform(-1, 1, (48, 3))
                moved += [mj_ray_geom(self.model, self.data, g, o, (p - o) / np.linalg.norm(p - o) * self.length[i])
                          for p in aim]
            gap = abs(base - target[i]) if base >= 0 else np.inf
            found = [m for m in (base, *moved) if m >= 0]
            out[k] = any((m >= 0) != (base >= 0) for m in moved) or (target[i] >= 0 and (
                any(abs(m - target[i]) < gap / 2 for m in found)  # a jump: some moved ray lands near ours
                or min(found, default=np.inf) <= target[i] <= max(found, default=-np.inf)))  # within their range
        return out

    def in_band(self, eps: float, rays: np.ndarray | None = None, t: np.ndarray | None = None,
                target: np.ndarray | None = None) -> np.ndarray:
        """Rays for which hit/miss of this geom is within rounding (see module docstring); the other
        types are probed at ``rays`` (indices; distance ``t`` there, 0 on a miss; ``target`` the
        other cast's distance, < 0 for a miss) only."""
        tol = 4 * (eps + U64) * self.S
        r = np.where(self.r > 0, self.r, 1.0)
        sph = np.abs(self.h - self.r) <= tol + 2 * U64 * self.f**2 / r
        pla = np.abs(self.nu) <= 8 * (eps + U64)
        # near a finite plane's edge: where the ray meets the plane, within the distance bound
        with np.errstate(divide="ignore", invalid="ignore"):
            tp = np.where(self.nu < 0, -self.nw / self.nu, 0.0)
        tp = np.where(np.isfinite(tp) & (tp >= 0), tp, 0.0)
        hit = self.o + tp[:, None] * self.u - self.c
        slack = self.bound(tp, eps) + tol
        for k in range(2):
            local = np.abs(_dot(self.axes[:, k], hit))
            pla |= (self.half[:, k] > 0) & (np.abs(local - self.half[:, k]) <= slack)
        band = self.on_surface(eps) | (self.sphere & sph) | (self.plane & pla)
        if rays is not None:
            rays = rays[self.other[rays]]
            band[rays] = self.probe(rays, eps, t, target)
        return band


def _near_mesh_edge(model: mujoco.MjModel, data: mujoco.MjData, geom: int, point: np.ndarray, width: float) -> bool:
    """Whether a world-frame point lies within ``width`` of an edge (or vertex) of mesh geom ``geom``."""
    from .kernels.assets import mesh_triangles

    vert, face = mesh_triangles(model, int(model.geom_dataid[geom]))
    local = data.geom_xmat[geom].reshape(3, 3).T @ (point - data.geom_xpos[geom])
    a = vert[face].astype(np.float64).reshape(-1, 3)  # each face's edges v0 v1, v1 v2, v2 v0
    b = vert[face[:, [1, 2, 0]]].astype(np.float64).reshape(-1, 3)
    ab = b - a
    s = np.clip(np.einsum("ij,ij->i", local - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    return bool(np.min(np.linalg.norm(a + s[:, None] * ab - local, axis=1), initial=np.inf) <= width)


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
        """The number of rays judged."""
        return self.status.size

    @property
    def failures(self) -> np.ndarray:
        """Flat indices of the rays judged WRONG_GEOM or WRONG_DIST."""
        return np.flatnonzero(self.status >= WRONG_GEOM)

    @property
    def ok(self) -> bool:
        """True when no ray failed."""
        return self.failures.size == 0

    def summary(self) -> str:
        """One line: the count of each verdict, and the largest error and error / bound where both agree."""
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
    vec = np.asarray(vec, dtype=np.float64).reshape(-1, 3)
    geo_ours = _Geometry(model, data, o, u, g_ours, np.asarray(hits.normal).reshape(-1, 3), length, vec)
    geo_ref = _Geometry(model, data, o, u, g_ref, np.asarray(reference.normal).reshape(-1, 3), length, vec)

    both = (g_ours >= 0) & (g_ref >= 0)
    dt = np.where(both, np.abs(t_ours - t_ref), 0.0)
    same = g_ours == g_ref
    bound = np.where(same & both, geo_ref.bound(np.maximum(t_ref, 0), eps), 0.0)
    tie_bound = np.maximum(geo_ref.bound(np.maximum(t_ref, 0), eps), geo_ours.bound(np.maximum(t_ours, 0), eps))
    near_tie = both & ~same & (dt <= tie_bound)
    # a nearer answer than the reference is allowed only if our geom is within its band, and a
    # farther one (or a miss) only if the reference's geom is; the other types are probed only where
    # the answers differ
    ours_nearer = (g_ours >= 0) & ((g_ref < 0) | (t_ours < t_ref))
    differ = ~same & ~near_tie
    # (for those, the question is whether our answer is one mj_ray gives that geom within the band)
    ours_t = np.where(g_ours >= 0, t_ours, -1.0)
    flip_ok = np.where(ours_nearer,
                       geo_ours.in_band(eps, np.flatnonzero(differ & ours_nearer), np.maximum(t_ours, 0), ours_t),
                       geo_ref.in_band(eps, np.flatnonzero(differ & ~ours_nearer), np.maximum(t_ref, 0), ours_t))

    status = np.full(len(u), AGREE, np.int8)
    far_off = same & (dt > bound)
    status[far_off] = WRONG_DIST
    status[far_off & geo_ref.on_surface(eps)] = IN_BAND
    jump = np.flatnonzero(far_off & geo_ref.other)
    status[jump[geo_ref.probe(jump, eps, np.maximum(t_ref, 0), target=t_ours)]] = IN_BAND
    status[~same] = np.where(near_tie[~same] | flip_ok[~same], IN_BAND, WRONG_GEOM)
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
    bound = _Geometry(model, data, o, u, gid, np.asarray(hits.normal)).bound(t, UNIT_ROUNDOFF[precision], reference=False)
    return np.where(gid >= 0, bound / length, 0.0).reshape(np.shape(hits.geomid))


def surface_residual(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, hits: RayHits,
                     precision: str = "float32") -> tuple[np.ndarray, np.ndarray]:
    """(residual, allowed), in length units: how far each hit point ``pnt + dist * vec`` lies from its
    geom's surface (float64), and the most the tolerance model allows. A point moved by dt along the
    ray from the surface lies within ``2 |dt cos| + dt^2 / r`` of a sphere (cos: the ray's angle to
    the normal) and ``|dt (n . u)|`` of a plane, with |dt| <= :func:`distance_bound`. 0 on a miss;
    defined for spheres and planes (the other types report 0, 0)."""
    o, u, length = _rays(pnt, vec)
    gid = np.asarray(hits.geomid).reshape(-1)
    geo = _Geometry(model, data, o, u, gid, np.asarray(hits.normal))
    t = np.asarray(hits.dist, dtype=np.float64).reshape(-1) * length
    dt = distance_bound(model, data, pnt, vec, hits, precision).reshape(-1) * length
    rel = o + t[:, None] * u - geo.c
    dist_c = _norm(rel)
    cos = np.abs(_dot(rel, u)) / np.maximum(dist_c, 1e-300)
    r = np.where(geo.r > 0, geo.r, 1.0)
    residual = np.where(geo.sphere, np.abs(dist_c - geo.r), np.abs(_dot(geo.axes[:, 2], rel)))
    allowed = np.where(geo.sphere, 2 * dt * cos + dt**2 / r, dt * np.abs(geo.nu))
    shape = np.shape(hits.geomid)
    known = geo.sphere | geo.plane
    return np.where(known, residual, 0.0).reshape(shape), np.where(known, allowed, 0.0).reshape(shape)


def check(model: mujoco.MjModel, data: mujoco.MjData, pnt, vec, geomgroup=None, flg_static: bool = True,
          bodyexclude: int = -1, *, precision: str = "float32", device: str = "cpu") -> Comparison:
    """Cast with raysensor and with mj_ray, and judge the result with the tolerance model."""
    from .scene import ray

    hits = ray(model, data, pnt, vec, geomgroup, flg_static, bodyexclude, precision=precision, device=device)
    reference = mj_ray_reference(model, data, pnt, vec, geomgroup, flg_static, bodyexclude)
    return compare(model, data, pnt, vec, hits, reference, precision)
