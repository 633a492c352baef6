"""Simulated laser scanner for autonomous database creation (§4.2).

A pinhole range scanner looks at the object from a point on its bounding sphere of radius
``2 · s_obj_max`` and casts an ``n_side × n_side`` grid of rays (jittered by a random sub-pixel
offset and roll every scan) that just covers the mesh's bounding sphere. It is placed by the
widest-unexplored-cone strategy of §4.1.3: the cone with its vertex at the centroid of the
cumulative cloud that contains no cloud point and has the largest opening; the scanner sits where
the cone axis meets the bounding sphere and looks back along it.

Escaping local minima (the paper uses random directions after a fixed number of iterations):
every ``random_every``-th scan, and every scan after one that added (almost) nothing, goes in a
random direction — of 32 uniform candidates, the one farthest from all earlier scan directions.
A cone axis is also never chosen within ``tabu_deg`` of an earlier scan direction: a concave
corner, into which no scanner sees, would otherwise stay the widest cone for ever.

Scanning stops once the number of occupied fine voxels grew by less than ``min_gain`` over the
last ``patience`` scans (or at ``max_scans``).

Rays are cast with trimesh (Embree when ``embreex`` is installed, else the rtree intersector).
Each hit carries the face normal, turned towards the scanner, so that meshes that are not
watertight or not consistently wound still give outward normals on the visible side.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import trimesh

from ..geometry.voxel import occupied_voxel_ids



def check_positive_fields(obj, skip: tuple[str, ...] = ()) -> None:
    """Every int or float field of the dataclass ``obj`` must be a positive number of its type
    (``skip``: fields that may be 0 or negative); a ValueError names the field
    (:func:`tactile_jax.config.from_dict` puts the path of the mapping in front)."""
    for f in dataclasses.fields(obj):
        if f.name in skip or f.type not in (int, float, "int", "float"):
            continue
        v = getattr(obj, f.name)
        want = int if f.type in (int, "int") else float
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (want is int and not isinstance(v, int)):
            raise ValueError(f"{f.name}: expected {want.__name__}, got {v!r}")
        if not v > 0:
            raise ValueError(f"{f.name}: must be positive, got {v!r}")

@dataclass(frozen=True)
class ScannerConfig:
    """Parameters of the simulated laser scanner.

    n_side: rays per image side (n_side² rays per scan).
    s_obj_max: maximum object size; the scanner orbits at radius ``2 · s_obj_max`` (§4.1.3).
    coverage_res: voxel side for the coverage count (the database's fine resolution).
    min_gain, patience: stop when coverage grew by less than ``min_gain`` (fraction) over the last
      ``patience`` scans.
    min_scans, max_scans: bounds on the number of scans.
    random_every: every n-th scan goes in a random direction (escapes local minima).
    tabu_deg: a cone axis is not chosen within this angle of an earlier scan direction.
    n_directions: candidate cone axes (a Fibonacci sphere) for the widest-cone search.
    """

    n_side: int = 128
    s_obj_max: float = 0.20
    coverage_res: float = 0.0025
    min_gain: float = 0.005
    patience: int = 3
    min_scans: int = 8
    max_scans: int = 60
    random_every: int = 4
    tabu_deg: float = 20.0
    n_directions: int = 2000

    def __post_init__(self):
        check_positive_fields(self)


def fibonacci_sphere(n: int) -> np.ndarray:
    """(n, 3) nearly uniform unit vectors."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5 ** 0.5) * i
    return np.c_[np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)]


def widest_unexplored_cone(points: np.ndarray, directions: np.ndarray, max_points: int = 4000,
                           rng: np.random.Generator | None = None, exclude: np.ndarray | None = None,
                           exclude_angle: float = 0.0) -> tuple[np.ndarray, float, np.ndarray]:
    """The widest cone, vertex at the cloud's centroid, that holds no cloud point (§4.1.3, Fig. 6).

    Args:
      points: (N, 3) cumulative cloud; directions: (M, 3) candidate unit axes.
      max_points: the cloud is subsampled to at most this many points for speed.
      exclude, exclude_angle: (K, 3) unit axes already used and the angle (radians) around them
        in which no axis is chosen — a tabu list, so that a cone that cannot be seen into (a
        concave corner) is not chosen again and again.
    Returns:
      axis (3,), half-angle in radians, and the centroid (3,).
    """
    c = points.mean(0)
    if len(points) > max_points:
        rng = rng or np.random.default_rng(0)
        points = points[rng.choice(len(points), max_points, replace=False)]
    v = points - c
    v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    cos_max = (directions @ v.T).max(1)              # closest cloud direction to each axis
    if exclude is not None and len(exclude) and exclude_angle > 0:
        tabu = (directions @ np.asarray(exclude).T).max(1) > np.cos(exclude_angle)
        if not tabu.all():
            cos_max = np.where(tabu, np.inf, cos_max)
    best = int(np.argmin(cos_max))
    return directions[best], float(np.arccos(np.clip(cos_max[best], -1, 1))), c


def scan_once(mesh: trimesh.Trimesh, position: np.ndarray, target: np.ndarray, n_side: int,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One range image from ``position`` looking at ``target``: hit points and normals (K, 3)."""
    centre = mesh.bounding_sphere.primitive.center
    radius = mesh.bounding_sphere.primitive.radius
    fwd = target - position
    dist = np.linalg.norm(fwd)
    fwd = fwd / dist
    a = rng.uniform(0, 2 * np.pi)                    # random roll of the image grid
    tmp = np.array([1.0, 0, 0]) if abs(fwd[0]) < 0.9 else np.array([0, 1.0, 0])
    right = np.cross(fwd, tmp)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    right, up = np.cos(a) * right + np.sin(a) * up, -np.sin(a) * right + np.cos(a) * up
    # image plane half-size covering the bounding sphere as seen from the scanner
    d_c = max(np.linalg.norm(centre - position), radius * 1.01)
    half = np.tan(np.arcsin(min(radius / d_c, 0.999))) * 1.05
    g = (np.arange(n_side) + rng.uniform(0, 1, 2)[:, None]) / n_side * 2 - 1   # jittered grid
    gx, gy = np.meshgrid(g[0] * half, g[1] * half, indexing="ij")
    dirs = fwd + gx.reshape(-1, 1) * right + gy.reshape(-1, 1) * up
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.broadcast_to(position, dirs.shape)
    loc, ray_idx, tri_idx = mesh.ray.intersects_location(origins, dirs, multiple_hits=False)
    if len(loc) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    nrm = mesh.face_normals[tri_idx]
    flip = np.sum(nrm * dirs[ray_idx], axis=1) > 0
    nrm = np.where(flip[:, None], -nrm, nrm)
    return loc, nrm


def _random_direction(rng: np.random.Generator, used: np.ndarray, n_candidates: int = 32) -> np.ndarray:
    """A random unit vector: of ``n_candidates`` uniform ones, the farthest from the used ones."""
    c = rng.normal(size=(n_candidates, 3))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    if len(used) == 0:
        return c[0]
    return c[int(np.argmin((c @ used.T).max(1)))]


@dataclass
class ScanResult:
    points: np.ndarray        # (N, 3) all hits of all scans
    normals: np.ndarray       # (N, 3)
    positions: np.ndarray     # (S, 3) scanner positions
    coverage: list[int]       # occupied fine voxels after each scan


def scan_object(mesh: trimesh.Trimesh, config: ScannerConfig, rng: np.random.Generator) -> ScanResult:
    """Scan a mesh until coverage stops growing (see module docstring)."""
    dirs = fibonacci_sphere(config.n_directions)
    orbit = 2.0 * max(config.s_obj_max, float(mesh.extents.max()))
    pts, nrms, positions, coverage, used = [], [], [], [], []
    voxels: set = set()
    cum = np.zeros((0, 3))
    stuck = False
    for k in range(config.max_scans):
        if k == 0 or len(cum) < 3 or stuck or k % config.random_every == config.random_every - 1:
            axis = _random_direction(rng, np.array(used))
            vertex = cum.mean(0) if len(cum) else mesh.bounding_sphere.primitive.center
        else:
            axis, _, vertex = widest_unexplored_cone(cum, dirs, rng=rng, exclude=np.array(used),
                                                     exclude_angle=np.radians(config.tabu_deg))
        used.append(axis)
        position = vertex + orbit * axis
        p, n = scan_once(mesh, position, vertex, config.n_side, rng)
        positions.append(position)
        if len(p):
            pts.append(p)
            nrms.append(n)
            cum = np.concatenate([cum, p])
            voxels.update(occupied_voxel_ids(p, config.coverage_res).tolist())
        coverage.append(len(voxels))
        # a scan that added (almost) nothing: the cone is stuck, the next scan goes random
        stuck = len(coverage) > 1 and coverage[-1] - coverage[-2] <= config.min_gain * coverage[-1]
        if k + 1 >= max(config.min_scans, config.patience + 1):
            old = coverage[-1 - config.patience]
            if coverage[-1] - old <= config.min_gain * max(coverage[-1], 1):
                break
    if not pts:
        raise ValueError("the laser scanner hit nothing: is the mesh empty or degenerate?")
    return ScanResult(np.concatenate(pts), np.concatenate(nrms), np.array(positions), coverage)
