"""The masked point cloud at the estimators' boundary: a fixed-capacity (M, 3) buffer with a
validity mask (M,). Checked once, on shapes only (so also under jit, where shapes are known)."""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["masked_cloud", "per_point"]


def masked_cloud(points, mask, name: str = "points") -> tuple:
    """``(points, mask)`` checked: points (M, 3), mask (M,). A cloud with no slots at all
    (M = 0, e.g. ``np.zeros((0, 3))``) becomes one invalid slot, so it means what an all-False
    mask means ("no point yet") instead of failing inside a gather; every other shape is an
    error naming ``name``."""
    ps, ms = jnp.shape(points), jnp.shape(mask)
    if len(ps) != 2 or ps[1] != 3:
        raise ValueError(f"{name}: a cloud must be (M, 3), got shape {ps}")
    if ms != (ps[0],):
        raise ValueError(f"{name}: the mask must be ({ps[0]},), one flag per point, got shape {ms}")
    if ps[0] == 0:
        return jnp.zeros((1, 3), jnp.result_type(points)), jnp.zeros((1,), bool)
    return points, mask


def per_point(values, n_points: int, n_slots: int, fill, name: str):
    """A per-point array (M,) beside a cloud that :func:`masked_cloud` checked: ``n_points`` the
    cloud's M as given, ``n_slots`` its slots after the check. Its length must be M (else an
    error naming ``name``); a cloud of no slots became one invalid slot, and so does this
    array, holding ``fill``. None stays None."""
    if values is None:
        return None
    if jnp.shape(values) != (n_points,):
        raise ValueError(f"{name}: one value per point, ({n_points},), got shape {jnp.shape(values)}")
    return values if n_slots == n_points else jnp.full((n_slots,), fill, jnp.result_type(values))
