"""Built-in scenes for the demo, the benchmarks and the examples.

Lengths are in metres, angles in degrees (MJCF's default), positions in the world frame unless a
docstring says otherwise. Meshes are made here as vertex and face lists, written into the MJCF with
``<mesh vertex=... face=...>``: no files, no downloads.
"""

from __future__ import annotations

import mujoco
import numpy as np

# ---------------------------------------------------------------- meshes made in the XML


def capsule_mesh(radius: float, half_length: float, nu: int = 12, nv: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """A closed, convex, capsule-shaped triangle mesh along its z axis (``nu`` segments around, ``nv``
    rings per hemisphere): (vertices (V, 3), faces (F, 3)), wound counter-clockwise seen from outside."""
    step = np.pi / (2 * nv)  # polar angle from +z; the equator twice, one ring per hemisphere
    rings = [(k * step, half_length) for k in range(1, nv + 1)] + [(k * step, -half_length) for k in range(nv, 2 * nv)]
    phi = np.arange(nu) * 2 * np.pi / nu
    vert = [[0.0, 0.0, radius + half_length]]
    for theta, dz in rings:
        vert += [[radius * np.sin(theta) * np.cos(p), radius * np.sin(theta) * np.sin(p), radius * np.cos(theta) + dz]
                 for p in phi]
    vert.append([0.0, 0.0, -radius - half_length])
    return np.array(vert), _sphere_faces(len(rings), nu)


def _sphere_faces(nring: int, nu: int) -> np.ndarray:
    """Faces of a UV sphere: a top pole (vertex 0), ``nring`` rings of ``nu`` vertices, a bottom pole."""
    faces = [[0, 1 + j, 1 + (j + 1) % nu] for j in range(nu)]
    for r in range(nring - 1):
        a, b = 1 + r * nu, 1 + (r + 1) * nu
        for j in range(nu):
            j1 = (j + 1) % nu
            faces += [[a + j, b + j, b + j1], [a + j, b + j1, a + j1]]
    last, bottom = 1 + (nring - 1) * nu, 1 + nring * nu
    faces += [[last + j, bottom, last + (j + 1) % nu] for j in range(nu)]
    return np.array(faces)


def torus_mesh(major: float, minor: float, nu: int = 24, nv: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A closed, non-convex torus around its z axis: ring radius ``major``, tube radius ``minor``."""
    u, v = np.meshgrid(np.arange(nu) * 2 * np.pi / nu, np.arange(nv) * 2 * np.pi / nv, indexing="ij")
    rho = major + minor * np.cos(v)
    vert = np.stack([rho * np.cos(u), rho * np.sin(u), minor * np.sin(v)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return vert, faces


def star_prism_mesh(points: int, outer: float, inner: float, half_height: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed, non-convex star prism along z: ``points`` tips at radius ``outer``, notches at ``inner``."""
    n = 2 * points
    ang = np.arange(n) * np.pi / points
    r = np.where(np.arange(n) % 2 == 0, outer, inner)
    ring = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    vert = np.concatenate([[[0, 0, half_height]], np.column_stack([ring, np.full(n, half_height)]),
                           [[0, 0, -half_height]], np.column_stack([ring, np.full(n, -half_height)])])
    top, bottom = 0, n + 1
    faces = []
    for k in range(n):
        k1 = (k + 1) % n
        faces += [[top, 1 + k, 1 + k1], [bottom, bottom + 1 + k1, bottom + 1 + k],  # caps (fans from the centre)
                  [1 + k, bottom + 1 + k, bottom + 1 + k1], [1 + k, bottom + 1 + k1, 1 + k1]]  # side
    return vert, np.array(faces)


def rod_mesh(sides: int = 800, radius: float = 0.01, half_length: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """A closed rod along z, faceted as ALOHA's are drawn: ``sides`` side facets of two slivers each
    (1 m x 0.08 mm by default), fan caps: (vertices (2 sides + 2, 3), faces (4 sides, 3)), wound
    counter-clockwise seen from outside."""
    a = 2 * np.pi * np.arange(sides) / sides
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    vert = np.concatenate([np.column_stack([ring, np.full(sides, -half_length)]),
                           np.column_stack([ring, np.full(sides, half_length)]), [[0, 0, -half_length], [0, 0, half_length]]])
    k, n = np.arange(sides), (np.arange(sides) + 1) % sides
    faces = np.concatenate([np.column_stack([k, n, n + sides]), np.column_stack([k, n + sides, k + sides]),
                            np.column_stack([np.full(sides, 2 * sides), n, k]),
                            np.column_stack([np.full(sides, 2 * sides + 1), k + sides, n + sides])])
    return vert, faces.astype(np.int32)


def mesh_xml(name: str, mesh: tuple[np.ndarray, np.ndarray]) -> str:
    """``<mesh name=... vertex=... face=.../>`` of (vertices, faces)."""
    vert, faces = mesh
    return (f'<mesh name="{name}" vertex="{" ".join(f"{x:.5g}" for x in np.ravel(vert))}" '
            f'face="{" ".join(str(int(i)) for i in np.ravel(faces))}"/>')


# ---------------------------------------------------------------- the demo scene

_LEG = """<body name="{name}" pos="{x} {y} 0">
          <joint name="{name}_hip" type="hinge" axis="0 1 0"/>
          <geom name="{name}_thigh" type="capsule" fromto="0 0 0 0.08 0 -0.2" size="0.035" rgba=".85 .55 .15 1"/>
          <body pos="0.08 0 -0.2"><joint name="{name}_knee" type="hinge" axis="0 1 0"/>
            <geom name="{name}_shin" type="capsule" fromto="0 0 0 -0.06 0 -0.2" size="0.03" rgba=".25 .25 .3 1"/>
          </body>
        </body>"""

DEMO_XML = f"""<mujoco model="raysensor demo">
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <material name="grey" rgba=".6 .6 .6 1"/>
    {mesh_xml("ring", torus_mesh(0.32, 0.09, 28, 12))}
    {mesh_xml("head", star_prism_mesh(6, 0.13, 0.07, 0.05))}
  </asset>
  <worldbody>
    <light pos="0 0 5"/>
    <geom name="floor" type="plane" size="0 0 1" material="grey"/>
    <geom name="wall" type="plane" size="4 1.5 1" pos="4 0 1.5" euler="0 -90 0" rgba=".8 .7 .5 1"/>
    <geom name="big" type="sphere" size="0.6" pos="3 1.6 0.6" rgba=".9 .2 .2 1"/>
    <geom name="small" type="sphere" size="0.15" pos="0.7 0.45 0.15" rgba=".2 .8 .2 1"/>
    <body name="ball" pos="2.3 -1.6 0.4"><freejoint/><geom name="ball" type="sphere" size="0.4" rgba=".2 .3 .9 1"/></body>
    <geom name="crate" type="box" size="0.22 0.22 0.22" pos="1.25 1.0 0.22" euler="0 0 25" rgba=".7 .5 .3 1"/>
    <geom name="barrel" type="cylinder" size="0.18 0.3" pos="1.45 -0.05 0.3" rgba=".3 .5 .6 1"/>
    <geom name="ring" type="mesh" mesh="ring" pos="3.0 -0.8 0.42" euler="0 90 0" rgba=".5 .5 .55 1"/>
    <body name="arm" pos="0.9 -0.75 0">
      <geom name="pedestal" type="box" size="0.14 0.14 0.08" pos="0 0 0.08" rgba=".3 .3 .35 1"/>
      <body name="upper_arm" pos="0 0 0.16" euler="0 0 140">
        <joint name="shoulder_yaw" type="hinge" axis="0 0 1"/>
        <joint name="shoulder_pitch" type="hinge" axis="0 1 0"/>
        <geom name="upper_arm" type="capsule" fromto="0 0 0 0.1 0 0.45" size="0.05" rgba=".85 .55 .15 1"/>
        <body name="forearm" pos="0.1 0 0.45">
          <joint name="elbow" type="hinge" axis="0 1 0"/>
          <geom name="forearm" type="capsule" fromto="0 0 0 0.35 0 -0.05" size="0.04" rgba=".85 .55 .15 1"/>
          <body name="hand" pos="0.38 0 -0.05">
            <geom name="palm" type="box" size="0.03 0.07 0.03" rgba=".25 .25 .3 1"/>
            <geom name="finger_l" type="box" size="0.05 0.012 0.02" pos="0.07 0.05 0" rgba=".25 .25 .3 1"/>
            <geom name="finger_r" type="box" size="0.05 0.012 0.02" pos="0.07 -0.05 0" rgba=".25 .25 .3 1"/>
          </body>
        </body>
      </body>
    </body>
    <body name="dog" pos="1.9 0.35 0.45" euler="0 0 -35">
      <freejoint/>
      <geom name="torso" type="box" size="0.3 0.12 0.06" rgba=".85 .55 .15 1"/>
      <geom name="head" type="mesh" mesh="head" pos="0.38 0 0.1" euler="0 90 0" rgba=".25 .25 .3 1"/>
      {_LEG.format(name="front_left", x=0.24, y=0.15)}
      {_LEG.format(name="front_right", x=0.24, y=-0.15)}
      {_LEG.format(name="hind_left", x=-0.24, y=0.15)}
      {_LEG.format(name="hind_right", x=-0.24, y=-0.15)}
    </body>
    <body name="robot" pos="-1 0 0.5">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom name="chassis" type="sphere" size="0.2" rgba=".3 .3 .3 1"/>
      <camera name="depth" pos="0.25 0 0.3" xyaxes="0 -1 0 0.2 0 1" fovy="60" resolution="640 480"/>
      <site name="lidar" pos="0 0 0.3"/>
    </body>
  </worldbody>
</mujoco>"""


def demo_model() -> mujoco.MjModel:
    """The demo scene: a floor, a wall, spheres, a crate (box), a barrel (cylinder), a non-convex ring
    (mesh), a two-link arm (capsules, boxes), a four-legged robot (box torso, capsule legs, a
    non-convex star-shaped mesh head) and a sensor robot carrying a depth camera 'depth' and a lidar
    site 'lidar'."""
    return mujoco.MjModel.from_xml_string(DEMO_XML)


# ---------------------------------------------------------------- benchmark scenes


def spheres_model(nsphere: int, seed: int = 0) -> mujoco.MjModel:
    """A floor plane plus ``nsphere`` random spheres in front of a camera at the origin (benchmarks)."""
    return mujoco.MjModel.from_xml_string(spheres_xml(nsphere, seed))


def spheres_xml(nsphere: int, seed: int = 0) -> str:
    """The MJCF of :func:`spheres_model`."""
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(2, 12, nsphere), rng.uniform(-5, 5, nsphere), rng.uniform(0, 3, nsphere)])
    radius = rng.uniform(0.05, 0.5, nsphere)
    geoms = "".join(f'<geom type="sphere" size="{r:.4f}" pos="{p[0]:.4f} {p[1]:.4f} {p[2]:.4f}"/>'
                    for p, r in zip(pos, radius))
    xml = f"""<mujoco><worldbody><geom name="floor" type="plane" size="0 0 1"/>{geoms}
      <camera name="cam" pos="0 0 1.5" xyaxes="0 -1 0 0 0 1" fovy="60" resolution="640 480"/>
      <site name="lidar" pos="0 0 1.5"/></worldbody></mujoco>"""
    return xml


# Walker: a humanoid-like robot of 12 links (torso, head, two legs of thigh, shin and foot, two arms of
# upper arm and forearm), each link (name, parent, offset from the parent's frame, axis of the link in
# its frame: "z" pointing down from the joint or "x" forward, length, radius). Used by the benchmark
# scenes, as capsules or as meshes.
_WALKER_LINKS = [
    ("torso", None, (0, 0, 0), "up", 0.40, 0.08),
    ("head", "torso", (0, 0, 0.52), "up", 0.06, 0.09),
    *[(f"{side}_{part}", parent, offset, axis, length, radius)
      for side, y in (("left", 0.1), ("right", -0.1))
      for part, parent, offset, axis, length, radius in (
          ("thigh", "torso", (0, y, -0.12), "down", 0.42, 0.05),
          ("shin", f"{side}_thigh", (0, 0, -0.42), "down", 0.40, 0.04),
          ("foot", f"{side}_shin", (0, 0, -0.40), "forward", 0.16, 0.03))],
    *[(f"{side}_{part}", parent, offset, "down", length, radius)
      for side, y in (("left", 0.19), ("right", -0.19))
      for part, parent, offset, length, radius in (
          ("upper_arm", "torso", (0, y, 0.38), 0.28, 0.04),
          ("forearm", f"{side}_upper_arm", (0, 0, -0.28), 0.25, 0.035))],
]
WALKER_HEIGHT = 0.98  # torso joint above the soles in the straight pose


def _walker_xml(prefix: str, pos, yaw: float, rng: np.random.Generator, meshes: bool) -> str:
    """One walker (12 links under hinge joints, bent at random up to 25 degrees, plus a box pelvis for
    capsule walkers) with its torso joint at ``pos`` (world), turned by ``yaw`` degrees about z.
    ``meshes``: each link is a mesh geom (assets from :func:`_walker_assets`), else a capsule."""
    children: dict[str | None, list] = {}
    for link in _WALKER_LINKS:
        children.setdefault(link[1], []).append(link)

    def geom(name: str, axis: str, length: float, radius: float) -> str:
        half = length / 2
        centre, fromto, euler = {"up": ((0, 0, half), (0, 0, 0, 0, 0, length), (0, 0, 0)),
                                 "down": ((0, 0, -half), (0, 0, 0, 0, 0, -length), (0, 0, 0)),
                                 "forward": ((half - 0.04, 0, -0.03), (-0.04, 0, -0.03, length - 0.04, 0, -0.03),
                                             (0, 90, 0))}[axis]
        if meshes:
            return (f'<geom name="{prefix}{name}" type="mesh" mesh="walker_{name.split("_")[-1]}" '
                    f'pos="{_v(centre)}" euler="{_v(euler)}"/>')
        return f'<geom name="{prefix}{name}" type="capsule" fromto="{_v(fromto)}" size="{radius}"/>'

    def body(link) -> str:
        name, parent, offset, axis, length, radius = link
        bend = rng.uniform(-25, 25, 2) if parent else (0.0, 0.0)
        joint = f'<joint name="{prefix}{name}" type="hinge" axis="0 1 0"/>' if parent else "<freejoint/>"
        extra = "" if parent or meshes else f'<geom name="{prefix}pelvis" type="box" size="0.08 0.14 0.05" pos="0 0 -0.06"/>'
        inner = "".join(body(c) for c in children.get(name, []))
        where = _v(offset) if parent else _v(pos)
        euler = f"{bend[0]:.1f} {bend[1]:.1f} 0" if parent else f"0 0 {yaw:.1f}"
        return (f'<body name="{prefix}{name}" pos="{where}" euler="{euler}">{joint}'
                f'{geom(name, axis, length, radius)}{extra}{inner}</body>')

    return body(children[None][0])


def _walker_assets() -> str:
    """The mesh assets of a mesh walker: one capsule-shaped mesh per link kind (shared by left and
    right) and a non-convex star-prism head."""
    kinds = {name.split("_")[-1]: (length, radius) for name, _, _, _, length, radius in _WALKER_LINKS}
    xml = [mesh_xml(f"walker_{kind}", capsule_mesh(radius, length / 2, nu=10 if kind == "torso" else 8,
                                                   nv=4 if kind == "torso" else 3))
           for kind, (length, radius) in kinds.items() if kind != "head"]
    return "".join(xml) + mesh_xml("walker_head", star_prism_mesh(5, 0.1, 0.05, 0.05))


def _v(a) -> str:
    return " ".join(f"{x:.4g}" for x in np.ravel(a))


_CAMERA = """<camera name="cam" pos="0 0 1.5" xyaxes="0 -1 0 0 0 1" fovy="60" resolution="640 480"/>
      <site name="lidar" pos="0 0 1.5"/>"""


def capsule_robots_model(nwalker: int = 10, nsnake: int = 4, ncrate: int = 4, seed: int = 0) -> mujoco.MjModel:
    """A floor and capsule-chain robots in front of camera 'cam' at (0, 0, 1.5) looking along +x
    (benchmarks): ``nwalker`` walkers (12 capsules and a box pelvis each, joints bent at random),
    ``nsnake`` snakes (10 capsules each, lying on the floor) and ``ncrate`` box crates, placed at random
    in x 2..12 m, y -5..5 m."""
    rng = np.random.default_rng(seed)
    parts = []
    for k in range(nwalker):
        xy = (rng.uniform(2, 12), rng.uniform(-5, 5))
        parts.append(_walker_xml(f"w{k}_", (*xy, WALKER_HEIGHT + 0.05), rng.uniform(-180, 180), rng, meshes=False))
    for k in range(nsnake):
        link = '<geom name="s{k}_{i}" type="capsule" fromto="0 0 0 0.3 0 0" size="0.05"/>'
        chain = "".join(f'<body name="s{k}_{i}" pos="0.3 0 0" euler="0 0 {rng.uniform(-35, 35):.1f}">'
                        f'<joint type="hinge" axis="0 0 1"/>{link.format(k=k, i=i)}' for i in range(1, 10))
        parts.append(f'<body name="snake{k}" pos="{rng.uniform(2, 12):.3f} {rng.uniform(-5, 5):.3f} 0.05" '
                     f'euler="0 0 {rng.uniform(-180, 180):.1f}"><freejoint/>{link.format(k=k, i=0)}{chain}'
                     f'{"</body>" * 9}</body>')
    for k in range(ncrate):
        h = rng.uniform(0.2, 0.4)
        parts.append(f'<geom name="crate{k}" type="box" size="{h:.3f} {h:.3f} {h:.3f}" '
                     f'pos="{rng.uniform(2, 12):.3f} {rng.uniform(-5, 5):.3f} {h:.3f}" euler="0 0 {rng.uniform(0, 90):.1f}"/>')
    xml = f"""<mujoco model="capsule robots"><worldbody><geom name="floor" type="plane" size="0 0 1"/>
      {"".join(parts)}{_CAMERA}</worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def terrain_heights(n: int, seed: int = 0) -> np.ndarray:
    """(n, n) smooth random hills in [0, 1] (row-major from -y, as MuJoCo's height-field samples)."""
    rng = np.random.default_rng(seed)
    y, x = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    z = sum(rng.uniform(0.3, 1) / f * np.sin(2 * np.pi * (f * x + rng.uniform())) * np.cos(2 * np.pi * (f * y + rng.uniform()))
            for f in (1, 2, 3, 5, 8))
    z += 0.02 * rng.normal(size=z.shape)
    return (z - z.min()) / (z.max() - z.min())


TERRAIN_HALF, TERRAIN_CENTRE, TERRAIN_HEIGHT = 8.0, (9.0, 0.0), 1.5


def terrain_model(n: int = 128, nwalker: int = 2, nrock: int = 3, seed: int = 0) -> mujoco.MjModel:
    """A height-field terrain (``n`` x ``n`` samples over 16 x 16 m, hills up to 1.5 m, centred at
    x = 9 m) with ``nwalker`` capsule walkers standing on it and ``nrock`` boxes, seen by camera 'cam'
    at (0, 0, 2.5) looking along +x, 15 degrees down (benchmarks)."""
    rng = np.random.default_rng(seed)
    z = terrain_heights(n, seed)
    cx, cy = TERRAIN_CENTRE

    def ground(x: float, y: float) -> float:  # the sample nearest (x, y), in metres
        col = int(round((x - cx + TERRAIN_HALF) / (2 * TERRAIN_HALF) * (n - 1)))
        row = int(round((y - cy + TERRAIN_HALF) / (2 * TERRAIN_HALF) * (n - 1)))
        return TERRAIN_HEIGHT * float(z[row, col])

    parts = []
    for k in range(nwalker):
        x, y = 3.5 + 2.5 * k, rng.uniform(-1.5, 1.5)
        parts.append(_walker_xml(f"w{k}_", (x, y, ground(x, y) + WALKER_HEIGHT + 0.02), rng.uniform(-180, 180), rng,
                                 meshes=False))
    for k in range(nrock):
        x, y, h = rng.uniform(3, 12), rng.uniform(-4, 4), rng.uniform(0.2, 0.5)
        parts.append(f'<geom name="rock{k}" type="box" size="{h:.3f} {h * 0.8:.3f} {h * 0.6:.3f}" '
                     f'pos="{x:.3f} {y:.3f} {ground(x, y) + 0.3 * h:.3f}" euler="10 5 {rng.uniform(0, 90):.1f}"/>')
    xml = f"""<mujoco model="terrain"><asset>
      <hfield name="terrain" nrow="{n}" ncol="{n}" size="{TERRAIN_HALF} {TERRAIN_HALF} {TERRAIN_HEIGHT} 0.2"
              elevation="{" ".join(f"{h:.4f}" for h in z.ravel())}"/></asset>
      <worldbody><geom name="terrain" type="hfield" hfield="terrain" pos="{cx} {cy} 0"/>{"".join(parts)}
      <camera name="cam" pos="0 0 2.5" xyaxes="0 -1 0 0.2588 0 0.9659" fovy="60" resolution="640 480"/>
      <site name="lidar" pos="0 0 2.5"/></worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def mesh_robots_model(nwalker: int = 4, seed: int = 0) -> mujoco.MjModel:
    """A floor and ``nwalker`` walkers whose 12 links are mesh geoms (capsule-shaped meshes, 96-160
    triangles each, and a non-convex star-prism head; about 1100 triangles a walker), placed at random
    in x 2.5..6 m, y -2..2 m in front of camera 'cam' at (0, 0, 1.5) looking along +x (benchmarks)."""
    rng = np.random.default_rng(seed)
    walkers = "".join(_walker_xml(f"w{k}_", (rng.uniform(2.5, 6), rng.uniform(-2, 2), WALKER_HEIGHT + 0.05),
                                  rng.uniform(-180, 180), rng, meshes=True) for k in range(nwalker))
    xml = f"""<mujoco model="mesh robots"><asset>{_walker_assets()}</asset><worldbody>
      <geom name="floor" type="plane" size="0 0 1"/>{walkers}{_CAMERA}</worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)
