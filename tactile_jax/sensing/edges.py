"""Edge detection on tactile images (§5.1.1): Sobel and Canny in JAX, edge points in 3-D.

A tactile image is one pad's calibrated signal on its sensel grid, ``(rows, cols)`` (27 × 12 on the
high-resolution pad), row ``i`` along the pad's x axis and column ``j`` along its y axis (the
order of :meth:`~tactile_jax.PadSpec.sensel_xy`). All functions handle one image; vmap them over
pads, grasps or runs.

Why an image edge is an object edge. Edge following keeps the pad flat on a face (the controller
rotates it about its two in-plane axes to maximise contact, §5.1.2). Where the face ends inside the
pad, the image steps from the face's uniform reading to nothing between two neighbouring sensels.
The boundary of a patch on a curved surface instead fades over several sensels. Canny's
thresholds, in units of the calibrated peak signal e_max, tell the two apart.

Where the 3-D edge point goes. The step lies between the last sensel that reads and the first that
does not. Canny keeps one of those two pixels (non-maximum suppression); a parabola through the
gradient magnitude across the edge puts the point between them, to a fraction of the pitch
(the midpoint for an ideal step: at most half a pitch, 1.1-1.25 mm on the 324-sensel pad, from
the true edge). Its height is that of the sensel on the contact side (eq. 1-2), and eq. 3 maps it
into the world.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..config import param_tree


@param_tree
@dataclass(frozen=True)
class EdgeParams:
    """Canny settings (a parameter pytree: thresholds traced under jit, ``smooth`` static); magnitudes are in units of e_max per pixel.

    smooth: apply the 3 × 3 binomial (Gaussian) filter first (Canny's first stage). Off by default:
      the signal noise (1 % of e_max) is far below the thresholds, and smoothing spreads a step.
    high, low: hysteresis thresholds of the Sobel magnitude. A step of a face pressed to 2.5 mm
      (0.78 e_max) gives 0.39; the fading rim of a patch on a 5 cm sphere about 0.2 and below.
    end_radius: edge points within this many pitches of an end point give its direction.
    """

    smooth: bool = False
    high: float = 0.30
    low: float = 0.15
    end_radius: float = 4.0


def _pad_edge(img: jax.Array) -> jax.Array:
    return jnp.pad(img, 1, mode="edge")


def _shift(p: jax.Array, di: int, dj: int, shape) -> jax.Array:
    """The padded image ``p`` read at offset (di, dj) from each pixel of the unpadded shape."""
    r, c = shape
    return p[1 + di:1 + di + r, 1 + dj:1 + dj + c]


def smooth3(img: jax.Array) -> jax.Array:
    """3 × 3 binomial filter [1 2 1]ᵀ[1 2 1] / 16, borders replicated. (rows, cols) -> same."""
    p = _pad_edge(img)
    w = {-1: 1.0, 0: 2.0, 1: 1.0}
    return sum(w[a] * w[b] * _shift(p, a, b, img.shape) for a in (-1, 0, 1) for b in (-1, 0, 1)) / 16.0


def sobel(img: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Sobel derivatives (d/di, d/dj) per pixel, borders replicated (scipy.ndimage 'nearest').

    Normalised by 8, so a unit ramp gives 1 and a unit step between two pixels gives 1/2 on both.
    """
    p = _pad_edge(img)
    s = lambda a, b: _shift(p, a, b, img.shape)
    gi = ((s(1, -1) + 2 * s(1, 0) + s(1, 1)) - (s(-1, -1) + 2 * s(-1, 0) + s(-1, 1))) / 8.0
    gj = ((s(-1, 1) + 2 * s(0, 1) + s(1, 1)) - (s(-1, -1) + 2 * s(0, -1) + s(1, -1))) / 8.0
    return gi, gj


# the four gradient sectors of non-maximum suppression: 0°, 45°, 90°, 135° (in (i, j) axes)
_SECTOR_OFFSETS = ((1, 0), (1, 1), (0, 1), (1, -1))


def _sector(gi: jax.Array, gj: jax.Array) -> jax.Array:
    ang = jnp.mod(jnp.arctan2(gj, gi), jnp.pi)                    # [0, π)
    return jnp.mod(jnp.round(ang / (jnp.pi / 4)).astype(jnp.int32), 4)


def non_max_suppression(mag: jax.Array, gi: jax.Array, gj: jax.Array) -> jax.Array:
    """Keep a pixel where its magnitude is a maximum across the edge (bool, same shape).

    Ties go to the pixel on the lower side (``>=`` behind, ``>`` ahead), so an ideal step keeps one
    pixel and the edge stays one pixel wide. Outside the image the magnitude counts as 0.
    """
    p = jnp.pad(mag, 1)
    sec = _sector(gi, gj)
    keep = jnp.zeros(mag.shape, bool)
    for k, (di, dj) in enumerate(_SECTOR_OFFSETS):
        ahead, behind = _shift(p, di, dj, mag.shape), _shift(p, -di, -dj, mag.shape)
        keep = keep | ((sec == k) & (mag > ahead) & (mag >= behind))
    return keep


def _dilate(b: jax.Array) -> jax.Array:
    p = jnp.pad(b, 1)
    return jnp.any(jnp.stack([_shift(p, a, c, b.shape) for a in (-1, 0, 1) for c in (-1, 0, 1)]), 0)


def hysteresis(strong: jax.Array, weak: jax.Array) -> jax.Array:
    """Weak pixels 8-connected to a strong one, plus the strong ones.

    Grown by dilation until nothing changes (``lax.while_loop``; at most rows·cols rounds).
    """
    def body(c):
        e, _, i = c
        e2 = e | (weak & _dilate(e))
        return e2, jnp.any(e2 != e), i + 1

    e, _, _ = jax.lax.while_loop(lambda c: c[1] & (c[2] < weak.size), body,
                                 (strong & weak, jnp.array(True), jnp.int32(0)))
    return e


class EdgeImage(NamedTuple):
    """Canny's result for one image (all (rows, cols) unless stated).

    edge: bool edge pixels. magnitude, gi, gj: Sobel magnitude and derivatives (units of e_max).
    offset: (rows, cols, 2) sub-pixel position of the edge relative to the pixel centre, in
      pixels along (i, j) (zero off the edge).
    """

    edge: jax.Array
    magnitude: jax.Array
    gi: jax.Array
    gj: jax.Array
    offset: jax.Array


def canny(img: jax.Array, e_max: float, params: EdgeParams = EdgeParams()) -> EdgeImage:
    """Canny edge detection of one tactile image (rows, cols) with a Sobel gradient."""
    x = img / e_max
    x = smooth3(x) if params.smooth else x
    gi, gj = sobel(x)
    mag = jnp.sqrt(gi * gi + gj * gj)
    thin = non_max_suppression(mag, gi, gj)
    edge = hysteresis(thin & (mag >= params.high), thin & (mag >= params.low))
    # sub-pixel position across the edge: vertex of the parabola through the magnitude at the
    # pixel and its two neighbours along the quantised gradient direction
    p = jnp.pad(mag, 1)
    sec = _sector(gi, gj)
    off = jnp.zeros(img.shape + (2,))
    for k, (di, dj) in enumerate(_SECTOR_OFFSETS):
        a, b = _shift(p, -di, -dj, img.shape), _shift(p, di, dj, img.shape)
        den = a - 2 * mag + b
        ok = den < -1e-9
        s = jnp.clip(jnp.where(ok, 0.5 * (a - b) / jnp.where(ok, den, -1.0), 0.0), -0.5, 0.5)
        off = jnp.where((sec == k)[..., None], s[..., None] * jnp.array([di, dj], jnp.float32), off)
    return EdgeImage(edge, mag, gi, gj, jnp.where(edge[..., None], off, 0.0))


def edge_endpoints(edge: jax.Array, radius: int = 2) -> tuple[jax.Array, jax.Array]:
    """End points of thin edges and their outward 2-D directions, by mask filters (§5.1.2).

    An end point is an edge pixel with exactly one 8-neighbour on the edge (an edge that runs out
    of the image ends on its border pixel). Its direction is the sum of (p − q) over edge pixels q
    of the (2·radius + 1)² window around it, normalised: it points away from the edge, along it.

    Returns ``is_end`` (rows, cols) bool and ``direction`` (rows, cols, 2) in (i, j) pixel axes
    (zero where not an end).
    """
    e = edge.astype(jnp.float32)
    p = jnp.pad(e, 1)
    n_nb = sum(_shift(p, a, c, e.shape) for a in (-1, 0, 1) for c in (-1, 0, 1)) - e
    is_end = edge & (n_nb == 1)
    pr = jnp.pad(e, radius)
    r, c = e.shape
    d = jnp.zeros(e.shape + (2,))
    for a in range(-radius, radius + 1):
        for b in range(-radius, radius + 1):
            q = pr[radius + a:radius + a + r, radius + b:radius + b + c]
            d = d + q[..., None] * jnp.array([-a, -b], jnp.float32)
    n = jnp.sqrt(jnp.sum(d * d, -1, keepdims=True))
    d = jnp.where(n > 1e-6, d / jnp.where(n > 1e-6, n, 1.0), 0.0)
    return is_end, jnp.where(is_end[..., None], d, 0.0)


class PadEdges(NamedTuple):
    """3-D edge points and end points of one tactile image (world frame).

    points: (n, 3) edge points, n = rows·cols (one slot per pixel); mask: (n,) valid.
    ends: (n, 3) end points; end_dir: (n, 3) unit outward directions in the pad plane;
    end_mask: (n,) valid.
    """

    points: jax.Array
    mask: jax.Array
    ends: jax.Array
    end_dir: jax.Array
    end_mask: jax.Array


def pad_edges(img: jax.Array, p_pad: jax.Array, valid: jax.Array, pad_R_w: jax.Array, pad_t_w: jax.Array,
              pitch: tuple[float, float], e_max: float, params: EdgeParams = EdgeParams()) -> PadEdges:
    """Edge points of one pad in the world: Canny on the image, eq. 1-2 heights, eq. 3.

    Args:
      img: (rows, cols) calibrated signal. p_pad: (rows·cols, 3) contact points in the pad frame
        (eq. 1-2, :func:`~tactile_jax.sensing.sensor_model.contact_points_pad`); valid: (rows·cols,).
      pad_R_w, pad_t_w: (3, 3), (3,) the measured pad frame in the world.
      pitch: sensel spacing (m) along the pad's x (rows) and y (cols).
    """
    rows, cols = img.shape
    ed = canny(img, e_max, params)
    pitch_v = jnp.asarray(pitch, jnp.float32)
    # the sensel on the contact side of the step gives the height (eq. 1-2): the pixel itself if it
    # reads, else its neighbour along the gradient towards the higher signal
    sgn = jnp.sign(jnp.stack([ed.gi, ed.gj], -1))                       # towards higher signal
    step_ij = jnp.round(sgn).astype(jnp.int32)
    ii, jj = jnp.meshgrid(jnp.arange(rows), jnp.arange(cols), indexing="ij")
    ni = jnp.clip(ii + step_ij[..., 0], 0, rows - 1)
    nj = jnp.clip(jj + step_ij[..., 1], 0, cols - 1)
    v2 = valid.reshape(rows, cols)
    z2 = p_pad[:, 2].reshape(rows, cols)
    src_ok = v2 | v2[ni, nj]
    height = jnp.where(v2, z2, z2[ni, nj])
    xy = p_pad[:, :2].reshape(rows, cols, 2) + ed.offset * pitch_v
    p_local = jnp.concatenate([xy, height[..., None]], -1).reshape(-1, 3)
    mask = (ed.edge & src_ok).reshape(-1)
    pts = p_local @ pad_R_w.T + pad_t_w
    is_end, d2 = edge_endpoints(ed.edge & src_ok)
    # refine each end's direction with the sub-pixel edge points near it: the principal axis of
    # those within ``end_radius`` pitches, signed like the mask-filter direction (a staircase of
    # pixels along a slightly turned edge makes the mask direction wobble by tens of degrees)
    xy_f = xy.reshape(-1, 2)
    near = (jnp.linalg.norm((xy_f[:, None] - xy_f[None]) / pitch_v, axis=-1) <= params.end_radius) & mask[None]
    w = near.astype(jnp.float32)
    cnt = jnp.maximum(w.sum(1), 1.0)
    mu = (w @ xy_f) / cnt[:, None]
    dq = xy_f[None] - mu[:, None]                                             # (n, n, 2)
    C = jnp.einsum("ab,abi,abj->aij", w, dq, dq) / cnt[:, None, None]
    # principal axis of a 2 × 2 covariance in closed form
    ang = 0.5 * jnp.arctan2(2 * C[:, 0, 1], C[:, 0, 0] - C[:, 1, 1])
    axis = jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)
    d_mask = (d2 * pitch_v).reshape(-1, 2)
    axis = jnp.where(jnp.sum(axis * d_mask, -1, keepdims=True) < 0, -axis, axis)
    d2r = jnp.where((w.sum(1) >= 3)[:, None], axis, d_mask)
    d_local = jnp.concatenate([d2r, jnp.zeros((rows * cols, 1))], -1)
    n = jnp.linalg.norm(d_local, axis=-1, keepdims=True)
    d_local = jnp.where(n > 1e-9, d_local / jnp.where(n > 1e-9, n, 1.0), 0.0)
    return PadEdges(jnp.where(mask[:, None], pts, 0.0), mask, jnp.where(is_end.reshape(-1, 1), pts, 0.0),
                    d_local @ pad_R_w.T, is_end.reshape(-1) & mask)


def pad_pitch(rows: int, cols: int, size_x: float, size_y: float) -> tuple[float, float]:
    """Sensel spacing (m) along x and y of a pad grid."""
    return float(size_x / rows), float(size_y / cols)


__all__ = ["EdgeParams", "EdgeImage", "PadEdges", "smooth3", "sobel", "non_max_suppression",
           "hysteresis", "canny", "edge_endpoints", "pad_edges", "pad_pitch"]
