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

from math import comb

import jax
import jax.numpy as jnp
import numpy as np

from ..estimation.icp import icp
from ..estimation.likelihood import log_contact_likelihood
from ..geometry.se3 import make_pose

_FLIPS = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], np.float32)
_QUARTER_X = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float32)      # 90° about x
#: (8, 3, 3) the proper rotations tried as part j's frame in part i's frame.
INITIAL_ROTATIONS = np.concatenate([np.stack([np.diag(f) for f in _FLIPS]),
                                    np.stack([np.diag(f) @ _QUARTER_X for f in _FLIPS])])


def part_fit_residual(fields, fine_points, fine_normals, p_i: jax.Array, m_i: jax.Array,
                      j: jax.Array, d_clamp: float = 0.01, max_iter: int = 20) -> jax.Array:
    """RMS distance (m) of points ``p_i`` (n, 3, part i's frame; mask ``m_i`` (n,)) to part ``j``'s
    surface after the best registration (module docstring), each distance clamped at ``d_clamp``.
    That is eq. 6 with d_outlier = ``d_clamp``, the score recognition ranks parts by:
    d_clamp · √(−log p_cont). ``fields``, ``fine_points`` (P, Nf, 3), ``fine_normals``: the part
    database's stacked clouds. ()."""

    def one(R0):
        T, _ = icp(fields, fine_points, j, make_pose(jnp.asarray(R0), jnp.zeros(3)), p_i, m_i, fine_normals,
                   max_iter=max_iter, d_max=0.03, max_translation=0.1, max_rotation=float(np.pi))
        return d_clamp * jnp.sqrt(-log_contact_likelihood(fields, j, T, p_i, m_i, d_clamp))

    return jnp.min(jax.vmap(one)(jnp.asarray(INITIAL_ROTATIONS)))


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
                    batch: int = 512, seed: int = 0, progress: bool = False) -> np.ndarray:
    """(P, P) residuals: entry [i, j] is the RMS distance (m) of part i's fine points (at most
    ``n_points``, :func:`part_surface_subsets`) to part j after registration
    (:func:`part_fit_residual`). The diagonal is the distance field's floor, about 1 mm. Pairs are
    evaluated ``batch`` at a time under one jit (vmap over pairs)."""
    d = part_db.parts
    P = len(d.names)
    sub, sub_m = part_surface_subsets(part_db, n_points, seed)

    @jax.jit
    def run(ii, jj):
        return jax.vmap(lambda i, j: part_fit_residual(d.field, d.fine_points, d.fine_normals, sub[i], sub_m[i], j,
                                                       d_clamp, max_iter))(ii, jj)

    pairs = np.stack(np.meshgrid(np.arange(P), np.arange(P), indexing="ij"), -1).reshape(-1, 2)
    out = np.empty(len(pairs), np.float32)
    starts = range(0, len(pairs), batch)
    if progress:
        from tqdm.auto import tqdm
        starts = tqdm(starts, desc="part fit matrix", unit="batch")
    for s in starts:
        b = pairs[s:s + batch]
        pad = np.concatenate([b, np.repeat(b[-1:], batch - len(b), 0)])       # one shape
        out[s:s + len(b)] = np.asarray(run(jnp.asarray(pad[:, 0]), jnp.asarray(pad[:, 1])))[:len(b)]
    return out.reshape(P, P)


def tie_chance(n_tied: int, n_right: int, k: int = 5) -> float:
    """The chance that k parts drawn without replacement from ``n_tied`` tied parts include one of
    the ``n_right`` right ones: 1 − C(n_tied − n_right, k) / C(n_tied, k)."""
    if n_right <= 0:
        return 0.0
    if n_tied - n_right < k:
        return 1.0
    return 1.0 - comb(n_tied - n_right, k) / comb(n_tied, k)


def part_ambiguity(residual: np.ndarray, part_object: np.ndarray, tol: float = 0.002, k: int = 5):
    """Per part i: the parts that fit i's surface within ``tol`` (RMS, m), split into those of
    i's own object and those of others, and the chance of a right part in a top-k drawn among them.

    Returns a dict of (P,) arrays: ``same`` (parts of i's object that fit, i included), ``other``
    (parts of other objects that fit) and ``chance`` (:func:`tie_chance`).
    """
    po = np.asarray(part_object)
    fits = residual <= tol
    np.fill_diagonal(fits, True)
    same = np.array([int(np.sum(fits[i] & (po == po[i]))) for i in range(len(po))])
    other = np.array([int(np.sum(fits[i] & (po != po[i]))) for i in range(len(po))])
    chance = np.array([tie_chance(s + o, s, k) for s, o in zip(same, other)])
    return {"same": same, "other": other, "chance": chance}
