"""Built-in object catalog, generated in code with trimesh (no downloads).

Every object is a watertight triangle mesh in metres, in its own object frame: z up, origin at
the centre of the axis-aligned bounding box. The catalog holds the 45 objects of the paper's
database (``paper45``, Fig. 7: none longer than 20 cm, all graspable by a SeeGrip-sized hand) plus
the nine shapes of Appendix A (``features9``), which are kept apart because the 15 cm sphere is
30 cm across.

Composite shapes are made with :func:`trimesh.creation.revolve`, :func:`trimesh.creation.
extrude_polygon` and boolean unions/differences with the manifold3d engine, so they stay
watertight. Several shapes are deliberately similar (cube/cuboid/box, nut/hex prism/washer,
cup/mug, cans/cylinders, martini/wine glass, cones), as in the paper's database.

Beyond the paper, large databases (issue 25) need many objects: every ``paper45`` object has
procedural *variants* of other proportions (``cuboid_v03``: :func:`variant_stretch`), and the
subsets ``variants100`` and ``variants500`` are paper45 followed by its first 55 and 455 variants.

Public entry points: :data:`SUBSETS`, :func:`object_names`, :func:`make_object`,
:func:`make_subset`, :func:`variant_stretch`.
"""

from __future__ import annotations

import functools
import re
import zlib
from collections.abc import Callable

import numpy as np
import shapely.geometry as sg
import shapely.affinity as sa
import trimesh
from trimesh import creation

cm = 0.01
_SECTIONS = 40  # angular resolution of revolved and round shapes


# --------------------------------------------------------------------------- helpers
def _rev(profile_rz: list[tuple[float, float]], sections: int = _SECTIONS) -> trimesh.Trimesh:
    """Revolve an (r, z) profile (in cm) about z. End points on the axis close the solid."""
    return creation.revolve(np.asarray(profile_rz, float) * cm, sections=sections)


def _union(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.union(list(meshes), engine="manifold")


def _diff(a: trimesh.Trimesh, *b: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.difference([a, *b], engine="manifold")


def _box(x: float, y: float, z: float, at=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    return creation.box(extents=np.array([x, y, z]) * cm,
                        transform=trimesh.transformations.translation_matrix(np.array(at) * cm))


def _cyl(r: float, h: float, at=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), sections=_SECTIONS):
    T = trimesh.geometry.align_vectors([0, 0, 1], np.asarray(axis, float))
    T[:3, 3] = np.asarray(at) * cm
    return creation.cylinder(radius=r * cm, height=h * cm, sections=sections, transform=T)


def _sphere(r: float, at=(0.0, 0.0, 0.0), subdivisions: int = 3) -> trimesh.Trimesh:
    m = creation.icosphere(subdivisions=subdivisions, radius=r * cm)
    m.apply_translation(np.asarray(at) * cm)
    return m


def _extrude(poly: sg.Polygon, h: float) -> trimesh.Trimesh:
    """Extrude a shapely polygon given in cm along z by ``h`` cm."""
    return creation.extrude_polygon(sa.scale(poly, cm, cm, origin=(0, 0)), h * cm)


def _handle(major: float, minor: float, x: float, z: float, keep: float = 0.0) -> trimesh.Trimesh:
    """A C-shaped handle: the part of a torus in the xz-plane, centred at (x, 0, z) cm, that lies
    at local x >= ``keep`` cm (0 keeps one half)."""
    ring = creation.torus(major * cm, minor * cm, major_sections=40, minor_sections=16)
    ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    s = 2 * (major + minor) + 1
    half = _box(s, s, s, at=(keep + s / 2, 0, 0))
    part = trimesh.boolean.intersection([ring, half], engine="manifold")
    part.apply_translation(np.array([x, 0.0, z]) * cm)
    return part


def _regular_polygon(n: int, r: float, rot: float = 0.0) -> sg.Polygon:
    a = rot + 2 * np.pi * np.arange(n) / n
    return sg.Polygon(np.c_[r * np.cos(a), r * np.sin(a)])


# --------------------------------------------------------------------------- objects
def pitcher():
    body = _rev([(0, 0), (4.5, 0), (5.5, 3), (6.0, 8), (5.0, 13), (4.2, 16), (4.8, 18), (4.3, 18),
                 (3.7, 16.2), (4.4, 13), (5.3, 8), (4.8, 3.2), (3.9, 0.6), (0, 0.6)])
    handle = _handle(3.6, 0.8, 4.6, 9.5)
    spout = _rev([(0, 0), (1.8, 0), (0.6, 3.0), (0, 3.0)], sections=16)
    spout.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 3, [0, 1, 0]))
    spout.apply_translation(np.array([-3.6, 0, 15.5]) * cm)
    return _union(body, handle, spout)


def cuboid():
    return _box(12, 7, 5)


def sphere():
    return _sphere(5)


def nut():
    hexa = _regular_polygon(6, 3.5)
    return _extrude(hexa.difference(sg.Point(0, 0).buffer(1.6, quad_segs=10)), 2.6)


def teapot():
    body = _rev([(0, 0), (4.5, 0), (6.8, 2.5), (7.2, 5), (6.2, 8.5), (3.5, 10.2), (0, 10.2)])
    lid_knob = _sphere(1.1, at=(0, 0, 10.6), subdivisions=2)
    spout = _rev([(0, 0), (1.4, 0), (0.7, 5.8), (0, 5.8)], sections=16)
    spout.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 4, [0, 1, 0]))
    spout.apply_translation(np.array([-5.2, 0, 3.8]) * cm)
    handle = _handle(2.6, 0.7, 6.4, 5.5, keep=-0.8)
    return _union(body, lid_knob, spout, handle)


def martini_glass():
    return _rev([(0, 0), (4.0, 0), (4.0, 0.4), (0.6, 0.7), (0.5, 9.0), (6.0, 17.0), (5.7, 17.0),
                 (0.3, 9.6), (0, 9.6)])


def wine_glass():
    return _rev([(0, 0), (3.6, 0), (3.6, 0.4), (0.6, 0.7), (0.5, 8.0), (2.8, 9.5), (3.8, 12.5),
                 (3.4, 17.5), (3.1, 17.5), (3.5, 12.5), (2.6, 9.9), (0, 9.2)])


def mug():
    cup = _rev([(0, 0), (4.0, 0), (4.0, 10), (3.6, 10), (3.6, 0.6), (0, 0.6)])
    return _union(cup, _handle(2.8, 0.7, 4.0, 5.0))


def cup():
    return _rev([(0, 0), (3.6, 0), (4.4, 11), (4.0, 11), (3.2, 0.6), (0, 0.6)])


def bottle():
    return _rev([(0, 0), (3.5, 0), (3.6, 11), (2.8, 13.5), (1.4, 15), (1.3, 18.5), (1.5, 18.7),
                 (1.5, 19.5), (0, 19.5)])


def bowl():
    a = np.linspace(0, np.pi / 2, 10)
    outer = [(8.0 * np.sin(t), 7.0 * (1 - np.cos(t))) for t in a]
    inner = [(7.6 * np.sin(t), 0.4 + 6.6 * (1 - np.cos(t))) for t in a[::-1]]
    return _rev([(0, 0)] + outer[1:] + [(7.6, 7.0)] + inner[:-1] + [(0, 0.4)])


def vase():
    z = np.linspace(0, 19, 16)
    r = 3.2 + 1.8 * np.sin(z / 19 * 1.6 * np.pi + 0.3)
    return _rev([(0, 0)] + list(zip(r, z)) + [(0, 19)])


def funnel():
    return _rev([(0.8, 0), (1.1, 0), (1.1, 5), (7.0, 14), (7.0, 14.4), (6.6, 14.4), (0.8, 5.3),
                 (0.8, 0)])


def wrench():
    handle = sg.box(-9.5, -0.9, 4.0, 0.9)
    head = sg.Point(5.5, 0).buffer(2.6, quad_segs=12)
    jaw = sg.box(5.0, -1.0, 8.5, 1.0)
    ring = sg.Point(-8.0, 0).buffer(1.7, quad_segs=12).difference(
        sa.translate(_regular_polygon(6, 1.0), -8.0, 0.0))
    shape = handle.union(head).difference(jaw).union(ring)
    return _extrude(shape, 0.8)


def l_bracket():
    return _extrude(sg.Polygon([(0, 0), (10, 0), (10, 1.2), (1.2, 1.2), (1.2, 8), (0, 8)]), 4.0)


def u_channel():
    return _extrude(sg.Polygon([(0, 0), (8, 0), (8, 5), (6.8, 5), (6.8, 1.2), (1.2, 1.2), (1.2, 5),
                                (0, 5)]), 12.0)


def i_beam():
    return _extrude(sg.Polygon([(0, 0), (7, 0), (7, 1), (4.1, 1), (4.1, 7), (7, 7), (7, 8), (0, 8),
                                (0, 7), (2.9, 7), (2.9, 1), (0, 1)]), 14.0)


def cross_prism():
    return _extrude(sg.box(-6, -1.5, 6, 1.5).union(sg.box(-1.5, -6, 1.5, 6)), 3.0)


def star_prism():
    a = np.pi / 2 + np.pi * np.arange(10) / 5
    r = np.where(np.arange(10) % 2 == 0, 6.0, 2.6)
    return _extrude(sg.Polygon(np.c_[r * np.cos(a), r * np.sin(a)]), 3.0)


def triangular_prism():
    return _extrude(_regular_polygon(3, 5.0, np.pi / 2), 12.0)


def hex_prism():
    return _extrude(_regular_polygon(6, 3.5), 9.0)


def washer():
    return _extrude(sg.Point(0, 0).buffer(4.5, quad_segs=16).difference(
        sg.Point(0, 0).buffer(2.0, quad_segs=12)), 1.2)


def bolt():
    head = _extrude(_regular_polygon(6, 2.2), 1.4)
    shaft = _cyl(1.0, 10.0, at=(0, 0, 6.3), sections=24)
    return _union(head, shaft)


def hammer():
    return _union(_cyl(1.3, 17.0, at=(0, 0, 8.5), sections=24), _box(12.0, 3.0, 3.0, at=(1.5, 0, 18.0)))


def dumbbell():
    x = (0, 1, 0)
    return _union(_sphere(3.0, at=(0, -6.5, 0)), _sphere(3.0, at=(0, 6.5, 0)),
                  _cyl(1.1, 10.0, axis=x, sections=24))


def can_soda():
    return _cyl(3.3, 11.5)


def can_food():
    return _union(_cyl(5.0, 11.0), _cyl(5.2, 0.6, at=(0, 0, 5.2)), _cyl(5.2, 0.6, at=(0, 0, -5.2)))


def cylinder(r: float, h: float) -> Callable[[], trimesh.Trimesh]:
    return lambda: _cyl(r, h)


def cone(r: float, h: float) -> Callable[[], trimesh.Trimesh]:
    return lambda: _rev([(0, 0), (r, 0), (0, h)])


def frustum():
    return _rev([(0, 0), (5.0, 0), (2.5, 10.0), (0, 10.0)])


def torus():
    return creation.torus(6.0 * cm, 2.0 * cm, major_sections=40, minor_sections=20)


def pipe_elbow():
    """A hollow 90° pipe bend with straight stubs (outer radius 2.2 cm, wall 0.5 cm), swept."""
    ring = sg.Point(0, 0).buffer(2.2, quad_segs=6).difference(sg.Point(0, 0).buffer(1.7, quad_segs=6))
    a = np.linspace(0, np.pi / 2, 13)
    path = np.vstack([[6, -4, 0], [6, -2, 0], np.c_[6 * np.cos(a), 6 * np.sin(a), 0 * a],
                      [-2, 6, 0], [-4, 6, 0]]) * cm
    return creation.sweep_polygon(sa.scale(ring, cm, cm, origin=(0, 0)), path)


def t_pipe():
    return _union(_cyl(2.0, 16.0, axis=(1, 0, 0), sections=24), _cyl(2.0, 8.0, at=(0, 0, 4.0), sections=24))


def capsule():
    return creation.capsule(height=10.0 * cm, radius=3.0 * cm, count=[20, 20])


def ellipsoid():
    m = _sphere(1.0)
    m.apply_scale([8.0, 5.0, 4.0])
    return m


def hemisphere():
    a = np.linspace(0, np.pi / 2, 12)
    return _rev([(6.0 * np.sin(t), 6.0 * np.cos(t)) for t in a] + [(0, 0)])


def pyramid():
    return creation.revolve(np.array([[0, 0], [7.0, 0], [0, 9.0]]) * cm, sections=4)


def octahedron():
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]) * 6.0 * cm
    return trimesh.convex.convex_hull(v)


def box(x, y, z):
    return lambda: _box(x, y, z)


def _a1_cylinder(r):
    return lambda: _cyl(r, 5.0, sections=64)


def _a1_sphere(r):
    return lambda: _sphere(r, subdivisions=4)


#: name -> (display name, factory). Insertion order is the catalog order.
_FACTORIES: dict[str, tuple[str, Callable[[], trimesh.Trimesh]]] = {
    # the paper's named objects
    "pitcher": ("Pitcher", pitcher),
    "cuboid": ("Cuboid", cuboid),
    "sphere": ("Sphere", sphere),
    "nut": ("Nut", nut),
    "teapot": ("Teapot", teapot),
    "martini_glass": ("Martini glass", martini_glass),
    # household
    "wine_glass": ("Wine glass", wine_glass),
    "mug": ("Mug", mug),
    "cup": ("Cup", cup),
    "bottle": ("Bottle", bottle),
    "bowl": ("Bowl", bowl),
    "vase": ("Vase", vase),
    "funnel": ("Funnel", funnel),
    "can_soda": ("Soda can", can_soda),
    "can_food": ("Food can", can_food),
    # tools and profiles
    "wrench": ("Wrench", wrench),
    "hammer": ("Hammer", hammer),
    "bolt": ("Bolt", bolt),
    "washer": ("Washer", washer),
    "l_bracket": ("L-bracket", l_bracket),
    "u_channel": ("U-channel", u_channel),
    "i_beam": ("I-beam", i_beam),
    "pipe_elbow": ("Pipe elbow", pipe_elbow),
    "t_pipe": ("T-pipe", t_pipe),
    "dumbbell": ("Dumbbell", dumbbell),
    # primitives (several deliberately similar)
    "cube_6cm": ("Cube 6 cm", box(6, 6, 6)),
    "cube_8cm": ("Cube 8 cm", box(8, 8, 8)),
    "box_flat": ("Flat box", box(15, 10, 2.5)),
    "hex_prism": ("Hexagonal prism", hex_prism),
    "triangular_prism": ("Triangular prism", triangular_prism),
    "cross_prism": ("Cross prism", cross_prism),
    "star_prism": ("Star prism", star_prism),
    "cylinder_r2_h15": ("Cylinder r2 h15", cylinder(2.0, 15.0)),
    "cylinder_r3_h12": ("Cylinder r3 h12", cylinder(3.0, 12.0)),
    "cylinder_r4_h10": ("Cylinder r4 h10", cylinder(4.0, 10.0)),
    "cylinder_r6_h8": ("Cylinder r6 h8", cylinder(6.0, 8.0)),
    "cone_r5_h12": ("Cone r5 h12", cone(5.0, 12.0)),
    "cone_r4_h15": ("Cone r4 h15", cone(4.0, 15.0)),
    "frustum": ("Frustum", frustum),
    "torus": ("Torus", torus),
    "capsule": ("Capsule", capsule),
    "ellipsoid": ("Ellipsoid", ellipsoid),
    "hemisphere": ("Hemisphere", hemisphere),
    "pyramid": ("Pyramid", pyramid),
    "octahedron": ("Octahedron", octahedron),
    # Appendix A (features9): outside paper45
    "a1_cube_5cm": ("A1 cube 5 cm", box(5, 5, 5)),
    "a1_cube_10cm": ("A1 cube 10 cm", box(10, 10, 10)),
    "a1_cylinder_r3": ("A1 cylinder r3 h5", _a1_cylinder(3.0)),
    "a1_cylinder_r5": ("A1 cylinder r5 h5", _a1_cylinder(5.0)),
    "a1_cylinder_r10": ("A1 cylinder r10 h5", _a1_cylinder(10.0)),
    "a1_sphere_r3": ("A1 sphere r3", _a1_sphere(3.0)),
    "a1_sphere_r5": ("A1 sphere r5", _a1_sphere(5.0)),
    "a1_sphere_r10": ("A1 sphere r10", _a1_sphere(10.0)),
    "a1_sphere_r15": ("A1 sphere r15", _a1_sphere(15.0)),
}

_PAPER45 = tuple(n for n in _FACTORIES if not n.startswith("a1_"))

#: Largest object extent of the paper's database (s_obj_max, §4.1.2), metres.
S_OBJ_MAX = 0.20

# ------------------------------------------------------------------ procedural variants (issue 25)
#: variants per paper45 object (``<name>_v01`` … ``<name>_v16``)
N_VARIANTS = 16
#: each axis is stretched by a factor in [1 / VARIANT_RANGE, VARIANT_RANGE] (log-uniform) ...
VARIANT_RANGE = 1.4
#: ... and at least one axis by VARIANT_MIN_CHANGE or more (or its inverse), so that no variant
#: is a near-copy of its object
VARIANT_MIN_CHANGE = 1.15
_VARIANT = re.compile(r"^(?P<base>.+)_v(?P<j>\d{2})$")


def variant_stretch(name: str, j: int) -> np.ndarray:
    """The (3,) axis factors of variant ``j`` (1 … :data:`N_VARIANTS`) of the paper45 object
    ``name``: a deterministic draw (seeded by the name and j), each factor log-uniform in
    [1/1.4, 1.4], kept only if one factor differs from 1 by at least 15 % (either way) and the
    stretched object's longest side stays within s_obj_max (0.20 m, the paper's largest object);
    otherwise drawn again. The stretch is along the object frame's axes, about its centre, so a
    variant of a watertight object is watertight, and a round object becomes an elliptic one."""
    if name not in _PAPER45:
        raise KeyError(f"variants exist for the paper45 objects only, not {name!r}")
    if not 1 <= j <= N_VARIANTS:
        raise ValueError(f"variant number must be 1..{N_VARIANTS}, got {j}")
    ext = np.ptp(_built(name)[0], axis=0)
    rng = np.random.default_rng([zlib.crc32(name.encode()), j])
    lo = np.log(VARIANT_RANGE)
    for _ in range(1000):
        f = np.exp(rng.uniform(-lo, lo, 3))
        if np.abs(np.log(f)).max() >= np.log(VARIANT_MIN_CHANGE) and (ext * f).max() <= S_OBJ_MAX:
            return f
    raise RuntimeError(f"no admissible stretch found for {name!r} variant {j}")  # pragma: no cover


def _variant_names(n: int) -> tuple[str, ...]:
    """The first n variants, round robin: variant 1 of every paper45 object, then variant 2, ..."""
    out = [f"{b}_v{j:02d}" for j in range(1, N_VARIANTS + 1) for b in _PAPER45]
    if n > len(out):
        raise ValueError(f"only {len(out)} variants exist, {n} asked for")
    return tuple(out[:n])


def _parse_variant(name: str) -> tuple[str, int] | None:
    m = _VARIANT.match(name)
    if m and m["base"] in _PAPER45 and 1 <= int(m["j"]) <= N_VARIANTS:
        return m["base"], int(m["j"])
    return None


#: Named subsets of the catalog.
SUBSETS: dict[str, tuple[str, ...]] = {
    "paper45": _PAPER45,
    "paper5": ("pitcher", "cuboid", "sphere", "nut", "teapot"),
    "edges20": ("pitcher", "teapot", "martini_glass", "cuboid", "nut", "cube_6cm", "cube_8cm",
                "box_flat", "hex_prism", "triangular_prism", "cross_prism", "star_prism",
                "l_bracket", "u_channel", "i_beam", "wrench", "bolt", "hammer", "pyramid",
                "octahedron"),
    "features9": tuple(n for n in _FACTORIES if n.startswith("a1_")),
    # large databases (issue 25): paper45, then its procedural variants
    "variants100": _PAPER45 + _variant_names(55),
    "variants500": _PAPER45 + _variant_names(455),
}


def object_names(subset: str = "paper45") -> tuple[str, ...]:
    """Names of a named subset (``paper45``, ``paper5``, ``edges20``, ``features9``) or ``all``."""
    if subset == "all":
        return tuple(_FACTORIES)
    if subset not in SUBSETS:
        raise KeyError(f"unknown object subset {subset!r}; choose one of {sorted(SUBSETS)} or 'all'")
    return SUBSETS[subset]


def display_name(name: str) -> str:
    """The human-readable name of a catalog object, e.g. ``'Martini glass'``, ``'Cuboid (variant 3)'``."""
    v = _parse_variant(name)
    if v is not None:
        return f"{_FACTORIES[v[0]][0]} (variant {v[1]})"
    return _FACTORIES[name][0]


@functools.lru_cache(maxsize=None)
def _built(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a catalog object (built once per process: the variants reuse it)."""
    mesh = _FACTORIES[name][1]()
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    mesh.merge_vertices()
    if mesh.volume < 0:  # a profile revolved the other way round
        mesh.invert()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    v.flags.writeable = False
    f.flags.writeable = False
    return v, f


def make_object(name: str) -> trimesh.Trimesh:
    """Build one catalog object: watertight, metres, origin at its bounding-box centre. A
    variant (``<name>_vNN``) is its object stretched by :func:`variant_stretch` about the centre."""
    v = _parse_variant(name)
    if name not in _FACTORIES and v is None:
        raise KeyError(f"unknown catalog object {name!r}; known: {', '.join(_FACTORIES)} and their "
                       f"variants <name>_v01 … _v{N_VARIANTS:02d} (paper45 objects only)")
    vert, faces = _built(v[0] if v else name)
    if v is not None:
        vert = vert * variant_stretch(*v)
    mesh = trimesh.Trimesh(vert.copy(), faces.copy(), process=False)
    mesh.metadata["name"] = name
    return mesh


def make_subset(subset: str = "paper45") -> dict[str, trimesh.Trimesh]:
    """All meshes of a subset, by name, in catalog order."""
    return {n: make_object(n) for n in object_names(subset)}
