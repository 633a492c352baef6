"""How alike the parts of a part database are: which parts a region of another part also fits.

Recognition by parts ranks parts by eq. 6, the fit of a region's contact points on a part. When
a region seen on part i fits part j of another object as well as it fits i, the two tie, and
no amount of sensing on that region can tell them apart. :func:`part_fit_matrix` measures this
for every ordered pair: part i's own surface points (its fine cloud, a stand-in for a fully
explored region) are registered onto part j, and the residual is the RMS distance that remains.
A small residual means that j *contains* i's shape (a short straight edge fits any longer
one), so the matrix is not symmetric.

Registration: part j's principal frame is put on part i's (both parts are stored in their own
principal frames, :mod:`tactile_jax.objects.parts`) under each of 8 proper rotations that keep the principal axes
(4 axis flips, each also turned 90° about the first axis, for cross-sections whose second and
third axes are nearly equal), each refined by point-to-plane ICP, and the best is kept. An
initial alignment can still miss a fit that exists, so the matrix overstates residuals, never
understates them: the ambiguity it reports is a lower bound.

:func:`tie_chance` turns the matrix into the chance that a ranking which cannot tell tied parts
apart (a uniform draw among them) puts a part of the right object among its top k: the rate
Fig. 19 would measure if part matching were perfect up to congruence.
"""

from __future__ import annotations

import dataclasses
import hashlib
from math import comb
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ..estimation.icp import icp
from ..estimation.likelihood import log_contact_likelihood
from ..files import set_aside, write_atomic
from ..geometry.se3 import inverse, make_pose
from ..objects.database import default_cache_dir

_FLIPS = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], np.float32)
_QUARTER_X = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float32)      # 90° about x
#: (8, 3, 3) the proper rotations tried as part j's frame in part i's frame.
INITIAL_ROTATIONS = np.concatenate([np.stack([np.diag(f) for f in _FLIPS]),
                                    np.stack([np.diag(f) @ _QUARTER_X for f in _FLIPS])])


def part_fit(fields, fine_points, fine_normals, p_i: jax.Array, m_i: jax.Array,
             j: jax.Array, d_clamp: float = 0.01, max_iter: int = 20):
    """:func:`part_fit_residual` and the registration that gives it: (residual (), T_j_i (4, 4)),
    T_j_i taking part i's frame into part j's (so ``T_j_i · p_i`` lies on part j)."""

    def one(R0):
        T, _ = icp(fields, fine_points, j, make_pose(jnp.asarray(R0), jnp.zeros(3)), p_i, m_i, fine_normals,
                   max_iter=max_iter, d_max=0.03, max_translation=0.1, max_rotation=float(np.pi))
        return d_clamp * jnp.sqrt(-log_contact_likelihood(fields, j, T, p_i, m_i, d_clamp)), T

    r, T = jax.vmap(one)(jnp.asarray(INITIAL_ROTATIONS))
    best = jnp.argmin(r)
    # ICP refines T_i_j, part j's pose in i's frame (i's points are its "world"); the inverse
    # takes i's points onto j
    return r[best], inverse(T[best])


def part_fit_residual(fields, fine_points, fine_normals, p_i: jax.Array, m_i: jax.Array,
                      j: jax.Array, d_clamp: float = 0.01, max_iter: int = 20) -> jax.Array:
    """RMS distance (m) of points ``p_i`` (n, 3, part i's frame; mask ``m_i`` (n,)) to part ``j``'s
    surface after the best registration (module docstring), each distance clamped at ``d_clamp``.
    That is eq. 6 with d_outlier = ``d_clamp``, the score recognition ranks parts by:
    d_clamp · √(−log p_cont). ``fields``, ``fine_points`` (P, Nf, 3), ``fine_normals``: the part
    database's stacked clouds. ()."""
    return part_fit(fields, fine_points, fine_normals, p_i, m_i, j, d_clamp, max_iter)[0]


def part_surface_subsets(part_db, n_points: int = 160, seed: int = 0):
    """Each part's fine points, a random subset of at most ``n_points`` kept in their stored
    order: (P, n_points, 3) in the part frame and (P, n_points) mask (the inputs of
    :func:`part_fit_matrix`)."""
    d = part_db.parts
    P = len(d.names)
    rng = np.random.default_rng(seed)
    fine, fmask = np.asarray(d.fine_points), np.asarray(d.fine_mask)
    sub = np.zeros((P, n_points, 3), np.float32)
    sub_m = np.zeros((P, n_points), bool)
    for i in range(P):
        idx = np.nonzero(fmask[i])[0]
        idx = np.sort(rng.choice(idx, min(n_points, len(idx)), replace=False))
        sub[i, :len(idx)], sub_m[i, :len(idx)] = fine[i, idx], True
    return jnp.asarray(sub), jnp.asarray(sub_m)


def part_fit_matrix(part_db, n_points: int = 160, d_clamp: float = 0.01, max_iter: int = 20,
                    batch: int = 512, seed: int = 0, progress: bool = False, poses: bool = False):
    """(P, P) residuals: entry [i, j] is the RMS distance (m) of part i's fine points (at most
    ``n_points``, :func:`part_surface_subsets`) to part j after registration
    (:func:`part_fit_residual`). The diagonal is the distance field's floor, about 1 mm. Pairs are
    evaluated ``batch`` at a time under one jit (vmap over pairs). With ``poses``, also the
    registrations (P, P, 4, 4): [i, j] is T_j_i of :func:`part_fit`."""
    d = part_db.parts
    P = len(d.names)
    sub, sub_m = part_surface_subsets(part_db, n_points, seed)

    @jax.jit
    def run(ii, jj):
        return jax.vmap(lambda i, j: part_fit(d.field, d.fine_points, d.fine_normals, sub[i], sub_m[i], j,
                                              d_clamp, max_iter))(ii, jj)

    pairs = np.stack(np.meshgrid(np.arange(P), np.arange(P), indexing="ij"), -1).reshape(-1, 2)
    batch = min(batch, len(pairs))                    # a small database: no padding beyond its pairs
    out = np.empty(len(pairs), np.float32)
    T_out = np.empty((len(pairs), 4, 4), np.float32)
    starts = range(0, len(pairs), batch)
    if progress:
        from tqdm.auto import tqdm
        starts = tqdm(starts, desc="part fit matrix", unit="batch")
    for s in starts:
        b = pairs[s:s + batch]
        pad = np.concatenate([b, np.repeat(b[-1:], batch - len(b), 0)])       # one shape
        r, T = run(jnp.asarray(pad[:, 0]), jnp.asarray(pad[:, 1]))
        out[s:s + len(b)], T_out[s:s + len(b)] = np.asarray(r)[:len(b)], np.asarray(T)[:len(b)]
    return (out.reshape(P, P), T_out.reshape(P, P, 4, 4)) if poses else out.reshape(P, P)


def tie_chance(n_tied: int, n_right: int, k: int = 5) -> float:
    """The chance that k parts drawn without replacement from ``n_tied`` tied parts include one of
    the ``n_right`` right ones: 1 − C(n_tied − n_right, k) / C(n_tied, k)."""
    if n_right <= 0:
        return 0.0
    if n_tied - n_right < k:
        return 1.0
    return 1.0 - comb(n_tied - n_right, k) / comb(n_tied, k)


def part_ambiguity(residual: np.ndarray, part_object: np.ndarray, tol: float = 0.002, k: int = 5,
                   part_class: np.ndarray | None = None):
    """Per part i: the parts that fit i's surface within ``tol`` (RMS, m), split into those of
    i's own object and those of others, and the chance of a right part in a top-k drawn among them.
    With ``part_class`` (:func:`congruent_classes`) the counts are of classes, not parts: a
    ranking of a merged database lists a class once.

    Returns a dict of (P,) arrays: ``same`` (parts of i's object that fit, i included), ``other``
    (parts of other objects that fit) and ``chance`` (:func:`tie_chance`).
    """
    po = np.asarray(part_object)
    fits = residual <= tol
    np.fill_diagonal(fits, True)
    if part_class is not None:
        pc = np.asarray(part_class)
        count = lambda sel: len(set(pc[sel].tolist()))
    else:
        count = lambda sel: int(np.sum(sel))
    same = np.array([count(fits[i] & (po == po[i])) for i in range(len(po))])
    other = np.array([count(fits[i] & (po != po[i])) for i in range(len(po))])
    chance = np.array([tie_chance(s + o, s, k) for s, o in zip(same, other)])
    return {"same": same, "other": other, "chance": chance}


def congruent_classes(residual: np.ndarray, part_object: np.ndarray, tol: float = 0.0015) -> np.ndarray:
    """(P,) int: each part's congruence class, named by its lowest-index member. Two parts of one
    object are congruent when each one's surface fits the other within ``tol`` (RMS, m; both
    entries of :func:`part_fit_matrix`, since one way alone also holds for a short edge on a
    long one); classes are the connected components of that relation (scipy). Parts of different
    objects are never merged: a class is a shape of one object, placed there once per member."""
    po = np.asarray(part_object)
    r = np.asarray(residual)
    if r.shape != (len(po), len(po)):
        raise ValueError(f"residual: expected ({len(po)}, {len(po)}) for {len(po)} parts, got {r.shape}")
    mutual = (r <= tol) & (r.T <= tol) & (po[:, None] == po[None, :])
    _, comp = connected_components(csr_matrix(mutual), directed=False)
    first = {}
    for i, c in enumerate(comp):
        first.setdefault(c, i)
    return np.array([first[c] for c in comp], np.int32)


def class_placements(T_obj_part: np.ndarray, part_class: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(P, 4, 4): where each part's class shape (its representative's points, in the
    representative's frame) sits on the object, T_obj_part[j] · T_j_rep with T_j_rep the
    registration of the representative onto part j (``poses`` of :func:`part_fit_matrix`). A
    class of n members is one shape with these n placements (a cube's 12 edges: 1 shape, 12
    placements); a representative's own placement is its T_obj_part up to a symmetry of its shape."""
    T = np.asarray(T_obj_part, np.float64)
    pc = np.asarray(part_class)
    return np.stack([T[j] @ np.asarray(poses, np.float64)[pc[j], j] for j in range(len(pc))]).astype(np.float32)


def distinctiveness(residual: np.ndarray, part_object: np.ndarray, tol: float = 0.002) -> np.ndarray:
    """(P,) e_p = 1 / n_p, n_p the number of objects (p's own included) with a part on which p's
    surface lies within ``tol`` (RMS, m; row p of :func:`part_fit_matrix`).

    Why 1 / n_p: a region whose match cannot tell the n_p objects' parts apart is, by that match,
    one of n_p objects with equal odds, so the match's evidence for its own object is the chance
    1 / n_p that a uniform draw among them is right (the quantity :func:`part_ambiguity` measures,
    here counted over objects rather than parts, so that congruent parts of one object count once).
    A unique part keeps e_p = 1."""
    po = np.asarray(part_object)
    fits = np.asarray(residual) <= tol
    np.fill_diagonal(fits, True)
    n = np.array([len(set(po[fits[i]].tolist()) | {int(po[i])}) for i in range(len(po))])
    return (1.0 / n).astype(np.float32)


def with_part_statistics(part_db, residual: np.ndarray, poses: np.ndarray | None = None,
                         congruent_tol: float = 0.0015, distinct_tol: float = 0.002):
    """``part_db`` with its congruence classes (:func:`congruent_classes`) and distinctiveness
    (:func:`distinctiveness`) set, from its fit matrix ``residual`` (:func:`part_fit_matrix`).
    With ``poses``, also the class placements (:func:`class_placements`) as a third return
    value; the part database itself keeps each part's own T_obj_part."""
    po = np.asarray(part_db.part_object)
    pc = congruent_classes(residual, po, congruent_tol)
    e = distinctiveness(residual, po, distinct_tol)
    out = dataclasses.replace(part_db, part_class=jnp.asarray(pc), evidence=jnp.asarray(e))
    if poses is None:
        return out
    return out, class_placements(np.asarray(part_db.T_obj_part), pc, poses)


def load_part_fit(part_db, out=None, n_points: int = 160, progress: bool = True):
    """:func:`part_fit_matrix` of ``part_db`` with its registrations, (residual (P, P), poses
    (P, P, 4, 4)), computed once (P² registrations: minutes for 180 parts on a 2-core CPU) and
    cached as ``partfit-<key>.npz`` in the database cache folder (``out``; default
    ``$TACTILE_JAX_CACHE``), the key a hash of the parts' clouds and ``n_points``. A cache entry
    of the wrong shape, non-finite or unreadable is set aside as ``.damaged`` (nothing is deleted)
    and computed again."""
    d = part_db.parts
    P = len(d.names)
    h = hashlib.sha256(b"tactile_jax-partfit-v2")   # v2: poses T_j_i (v1 held T_i_j)
    h.update(f"{P}-{n_points}".encode())
    for a in (d.fine_points, d.fine_mask):
        h.update(np.ascontiguousarray(np.asarray(a)).tobytes())
    path = Path(out if out is not None else default_cache_dir()) / f"partfit-{h.hexdigest()[:16]}.npz"
    if path.exists():
        try:
            with np.load(path) as z:
                R, T = z["residual"], z["poses"]
            if R.shape != (P, P) or T.shape != (P, P, 4, 4) or not np.isfinite(R).all():
                raise ValueError(f"shapes {R.shape}, {T.shape} for {P} parts, or non-finite residuals")
            return R, T
        except Exception as e:
            set_aside(path, what="part fit cache", why=e, then="computing it again")
    if progress:
        print(f"registering every part onto every part ({P * P} pairs) ...", flush=True)
    R, T = part_fit_matrix(part_db, n_points=n_points, progress=progress, poses=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda f: np.savez_compressed(f, residual=R, poses=T))
    return R, T


def load_part_statistics(part_db, out=None, n_points: int = 160, progress: bool = True):
    """:func:`with_part_statistics` of ``part_db`` from its cached fit matrix
    (:func:`load_part_fit`). Returns (part_db, a report: classes per object, their total, the
    mean distinctiveness)."""
    R, _ = load_part_fit(part_db, out, n_points, progress)
    out_db = with_part_statistics(part_db, R)              # the placements are not needed here
    classes = out_db.classes_per_object()
    return out_db, {"classes": classes, "n_classes": int(sum(classes.values())),
                    "mean_distinctiveness": float(np.asarray(out_db.evidence).mean())}
