"""Loading and validating user meshes (OBJ, STL, PLY, OFF, GLB/GLTF) with trimesh.

Real meshes are often not watertight and come in other units (millimetres, inches). Loading
accepts open meshes, can scale by a factor or normalise the longest side to ``max_extent``, and
can centre the mesh on its bounding box. Every problem is reported as a :class:`MeshLoadError`
naming the file and the reason; :func:`load_folder` with ``skip_bad=True`` collects them in a
report instead of stopping.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from .catalog import S_OBJ_MAX

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")


class MeshLoadError(ValueError):
    """A mesh file that cannot be used; ``path`` and ``reason`` say which and why."""

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


@dataclass(frozen=True)
class LoadOptions:
    """How user meshes are brought into the object frame.

    scale: multiply all coordinates (e.g. 0.001 for millimetres); applied first.
    max_extent: if set, scale so that the longest side is this many metres (after ``scale``).
    center: move the bounding-box centre to the origin.
    max_file_bytes: larger files are refused ("over the size limit").
    max_faces: meshes with more faces are refused ("over the size limit").
    min_size, max_size: the longest side (m, after scaling) must lie in [min_size, max_size]. A
      mesh outside is refused, and the error names the likely unit ("looks like millimetres:
      scale=0.001"), so a file in millimetres never builds a 150 m object. Between the paper's
      s_obj_max (0.20 m) and max_size a mesh is accepted with a note. Raise max_size for a
      really large object.
    """

    scale: float = 1.0
    max_extent: float | None = None
    center: bool = True
    max_file_bytes: int = 200 * 2**20
    max_faces: int = 500_000
    min_size: float = 0.01
    max_size: float = 1.0

    def __post_init__(self):
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"LoadOptions.scale must be a positive number, got {self.scale!r}")
        if self.max_extent is not None and not (np.isfinite(self.max_extent) and self.max_extent > 0):
            raise ValueError(f"LoadOptions.max_extent must be positive, got {self.max_extent!r}")
        if not (np.isfinite(self.min_size) and np.isfinite(self.max_size) and 0 < self.min_size < self.max_size):
            raise ValueError(f"LoadOptions.min_size and max_size: need 0 < min_size < max_size, got "
                             f"{self.min_size!r} and {self.max_size!r}")


def _size_problem(L: float, options: LoadOptions) -> str | None:
    """Why a longest side L (m, scaled) is refused, naming the likely unit; None if it is fine."""
    if options.min_size <= L <= options.max_size:
        return None
    given = options.scale != 1.0 or options.max_extent is not None
    hint = ""
    if not given:
        for factor, unit in ((0.001, "millimetres"), (0.01, "centimetres")):
            if 0.03 <= L * factor <= 0.5:
                hint = (f"; the file looks like {unit}: scale={factor:g} makes it {L * factor * 100:.3g} cm "
                        f"(db.scale=... or --scale ...)")
                break
    if L > options.max_size:
        return (f"too large: the longest side is {L:.3g} m, over max_size = {options.max_size:g} m{hint}; or "
                "give max_extent (the longest side in metres), or raise max_size for a really large object")
    return (f"too small: the longest side is {L * 1000:.3g} mm, under min_size = {options.min_size * 1000:g} mm "
            f"(a pad is about 3 cm wide){hint}; or give max_extent (the longest side in metres)")


@dataclass
class LoadReport:
    """What :func:`load_folder` loaded and what it skipped (path, reason)."""

    loaded: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)

    def __str__(self) -> str:
        lines = [f"loaded {len(self.loaded)} mesh(es), skipped {len(self.skipped)}"]
        lines += [f"  skipped {p}: {r}" for p, r in self.skipped]
        return "\n".join(lines)


def load_mesh(path: str | os.PathLike, options: LoadOptions = LoadOptions()) -> trimesh.Trimesh:
    """Load, validate and normalise one mesh file. Raises :class:`MeshLoadError`."""
    path = Path(path)
    if not path.is_file():
        raise MeshLoadError(path, "unreadable: no such file")
    size = path.stat().st_size
    if size > options.max_file_bytes:
        raise MeshLoadError(path, f"over the size limit: {size} bytes > {options.max_file_bytes}")
    if size == 0:
        raise MeshLoadError(path, "empty: the file has 0 bytes")
    try:
        # every format loads as a scene; its meshes become one, placed as in the scene (what
        # trimesh.load(force="mesh") does), and a scene of several meshes says so
        scene = trimesh.load_scene(str(path), process=False)
        n_meshes = sum(isinstance(g, trimesh.Trimesh) for g in scene.geometry.values())
        loaded = scene.to_mesh()
    except Exception as e:  # trimesh raises many types for broken files
        raise MeshLoadError(path, f"unreadable: {type(e).__name__}: {e}") from e
    if n_meshes > 1:
        log.warning("%s: a scene of %d meshes, merged into one object as placed in the scene; to get "
                    "one object per mesh, export each to its own file", path, n_meshes)
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshLoadError(path, "empty: no triangle geometry in the file")
    v = np.asarray(loaded.vertices, np.float64)
    f = np.asarray(loaded.faces, np.int64)
    if len(v) == 0 or len(f) == 0:
        raise MeshLoadError(path, "empty: the mesh has no faces")
    if not np.isfinite(v).all():
        raise MeshLoadError(path, f"{int((~np.isfinite(v)).any(1).sum())} vertices are NaN or inf")
    if len(f) > options.max_faces:
        raise MeshLoadError(path, f"over the size limit: {len(f)} faces > {options.max_faces}")
    if f.min() < 0 or f.max() >= len(v):
        raise MeshLoadError(path, "unreadable: face indices out of range")
    extent = np.ptp(v[np.unique(f)], axis=0)
    if extent.max() <= 0:
        raise MeshLoadError(path, "zero extent: all vertices coincide")
    mesh = trimesh.Trimesh(v, f, process=True)
    area = trimesh.triangles.area(mesh.triangles)
    good = area > 1e-12 * extent.max() ** 2
    if not good.any():
        raise MeshLoadError(path, "only degenerate faces (zero area)")
    mesh.update_faces(good)
    _orient(mesh, path)
    mesh.remove_unreferenced_vertices()
    mesh.apply_scale(options.scale)
    if options.max_extent is not None:
        mesh.apply_scale(options.max_extent / mesh.extents.max())
    if options.center:
        mesh.apply_translation(-mesh.bounds.mean(axis=0))
    L = float(mesh.extents.max())
    problem = _size_problem(L, options)
    if problem:
        raise MeshLoadError(path, problem)
    # thickness along the vertices' flattest direction (any orientation, not only an axis)
    v = np.asarray(mesh.vertices) - np.asarray(mesh.vertices).mean(0)
    thin_axis = np.linalg.svd(v, full_matrices=False)[2][-1]
    if np.ptp(v @ thin_axis) <= 1e-6 * L:
        raise MeshLoadError(path, "flat: all vertices lie in one plane, so the object has no volume to "
                                  "touch or scan; model a plate as a thin box")
    if L > S_OBJ_MAX:
        log.warning("%s: the longest side is %.2f m, over the paper's largest object (s_obj_max = %.2f m); "
                    "accepted", path, L, S_OBJ_MAX)
    if not mesh.is_watertight:
        log.info("%s: mesh is not watertight; accepted (normals are taken towards the scanner)", path)
    mesh.metadata["name"] = path.stem
    mesh.metadata["source"] = str(path)
    return mesh


def _orient(mesh: trimesh.Trimesh, path: Path) -> None:
    """Make one consistent, outward face orientation, in place, saying what changed.

    The simulator's signed field takes its sign, on a mesh that is not watertight, from the side
    of the closest surface sample's face normal. Two exports break that without any gap in the
    surface: a double-sided mesh (every triangle listed twice, once per side, so half the normals
    point in) and faces wound against their neighbours. Measured on pybullet's double-sided toy
    cube: contacts up to 30 mm off the mesh (experiments/results/open_mesh_contacts.md). The
    geometry is unchanged: a duplicated triangle is dropped (same three vertices), and a face
    keeps its vertices in another order.
    """
    n = len(mesh.faces)
    mesh.update_faces(mesh.unique_faces())
    if len(mesh.faces) < n:
        log.warning("%s: %d of %d faces repeat another face's three vertices (a double-sided export?); "
                    "one copy of each kept", path, n - len(mesh.faces), n)
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        log.warning("%s: faces wound against their neighbours; turned to one consistent winding", path)
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
        log.warning("%s: the faces' normals pointed inwards; turned outwards", path)


def load_folder(folder: str | os.PathLike, options: LoadOptions = LoadOptions(),
                skip_bad: bool = False) -> tuple[dict[str, trimesh.Trimesh], LoadReport]:
    """Load every mesh file (by suffix, sorted by name) in ``folder``.

    Returns the meshes by name (the file stem) and a :class:`LoadReport`. Without ``skip_bad``
    the first bad file raises :class:`MeshLoadError`. Two files of one stem (``mug.obj`` and
    ``mug.stl``) are refused before anything loads: the object's name would be ambiguous, and
    renaming one of them silently would give an object a name its user never chose.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise MeshLoadError(folder, "not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise MeshLoadError(folder, f"no mesh files ({', '.join(MESH_SUFFIXES)}) in the folder")
    stems: dict[str, list[str]] = {}
    for p in files:
        stems.setdefault(p.stem, []).append(p.name)
    same = {k: v for k, v in stems.items() if len(v) > 1}
    if same:
        k, v = next(iter(same.items()))
        raise MeshLoadError(folder, f"{' and '.join(v)} would both be the object {k!r}: an object's name is "
                                    "its file's stem; rename or remove one of them"
                                    + (f" ({len(same) - 1} more such name(s))" if len(same) > 1 else ""))
    meshes: dict[str, trimesh.Trimesh] = {}
    report = LoadReport()
    for p in files:
        try:
            m = load_mesh(p, options)
        except MeshLoadError as e:
            if not skip_bad:
                raise
            report.skipped.append((e.path, e.reason))
            continue
        name = p.stem
        m.metadata["name"] = name
        meshes[name] = m
        report.loaded.append(str(p))
    if not meshes:
        raise MeshLoadError(folder, "no usable mesh in the folder:\n" + str(report))
    return meshes, report
